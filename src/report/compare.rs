//! The paper's stated numbers beside ours, and the generated "where we differ"
//! sentences.

use super::checks::{self, Check};
use super::plot::format_number;
use super::series::Run;
use super::stats;
use crate::measure::Invariants;
use crate::records::Summary;
use serde::Serialize;

pub const PAPER_E0: f64 = 0.57;
pub const PAPER_CN0: f64 = 5.94;
pub const PAPER_B_AT_PEAK: f64 = 0.396;
pub const PAPER_B_AT_10: f64 = 0.314;
/// A run ending this close below 10 % still counts as reaching it (output cadence).
const EPS1_10_TOLERANCE: f64 = 0.0005;
/// Differences below these are read as agreement in the "where we differ" text:
/// about the scatter between DEM samples prepared the same way.
const E0_TOLERANCE: f64 = 0.02;
const CN0_TOLERANCE: f64 = 0.2;
const B_TOLERANCE: f64 = 0.03;
/// |ε2| above this in PSC means the ε2 = 0 servo visibly leaked.
const EPS2_LEAK: f64 = 1e-4;
/// Positions of the rows that `differences` reads back, in the order `table` builds them.
const ROW_E0: usize = 0;
const ROW_CN0: usize = 1;
const ROW_B_PEAK: usize = 2;
const ROW_B_10: usize = 3;
const ROW_PEAK_ORDER: usize = 4;

/// One row of the paper-vs-ours table. Numbers are `None` where the paper gives
/// none or the runs cannot provide one; the text columns say why.
#[derive(Clone, Debug, Serialize)]
pub struct TableRow {
    pub quantity: String,
    pub paper: Option<f64>,
    pub ours: Option<f64>,
    /// ours − paper
    pub difference: Option<f64>,
    pub paper_text: String,
    pub ours_text: String,
}

impl TableRow {
    fn numeric(quantity: &str, paper: f64, ours: Option<f64>, missing: &str) -> Self {
        TableRow {
            quantity: quantity.to_string(),
            paper: Some(paper),
            ours,
            difference: ours.map(|o| o - paper),
            paper_text: format!("{paper}"),
            ours_text: ours.map_or_else(|| missing.to_string(), |o| format!("{o:.3}")),
        }
    }

    fn unstated(quantity: &str, ours: Option<f64>, digits: usize) -> Self {
        TableRow {
            quantity: quantity.to_string(),
            paper: None,
            ours,
            difference: None,
            paper_text: "not given as a number (read off Fig. 2 only)".to_string(),
            ours_text: ours.map_or_else(|| "n/a".to_string(), |o| format!("{o:.digits$}")),
        }
    }
}

/// The run's one peak, of σI/σIII (`Invariants::peak`), and the ε1 and b there: the
/// summary's `peak` where present, else computed from the series so an incomplete summary
/// (or one written before `peak` existed) still gives a table.
#[derive(Clone, Copy, Debug, Default)]
pub struct Peak {
    pub ratio: Option<f64>,
    pub eps1: Option<f64>,
    pub b: Option<f64>,
}

pub fn peak(run: &Run) -> Peak {
    let rows = Invariants::peak(super::paths::invariants(run));
    let finite = |v: f64| Some(v).filter(|v| v.is_finite());
    let summary = run.summary.as_ref().map(|s| s.peak);
    let pick = |of: fn(&Invariants) -> f64| {
        summary
            .and_then(|p| finite(of(&p)))
            .or_else(|| finite(of(&rows)))
    };
    Peak {
        ratio: pick(|p| p.ratio),
        eps1: pick(|p| p.eps1),
        b: pick(|p| p.b),
    }
}

/// A value after isotropic compression: from either summary, else the first
/// finite sample of the series (the start of shear is the end of compression).
fn initial_value(
    ctc: &Run,
    psc: &Run,
    value: fn(&Summary) -> f64,
    column: fn(&Run) -> &[f64],
) -> Option<f64> {
    ctc.summary_value(value)
        .or_else(|| psc.summary_value(value))
        .or_else(|| {
            [ctc, psc]
                .into_iter()
                .find_map(|r| column(r).iter().copied().find(|v| v.is_finite()))
        })
}

/// b of the PSC run interpolated at ε1 = 10 %; `None` if the run stops short.
pub fn b_at_10_percent(psc: &Run) -> Option<f64> {
    let pairs = stats::finite_sorted_pairs(&psc.series.eps1, &psc.series.b);
    let last = pairs.last()?;
    if last.0 >= 0.1 {
        stats::interpolate(&pairs, 0.1)
    } else if last.0 >= 0.1 - EPS1_10_TOLERANCE {
        Some(last.1)
    } else {
        None
    }
}

fn max_eps1(run: &Run) -> Option<f64> {
    stats::finite_range(&run.series.eps1).map(|r| r.1)
}

pub fn table(ctc: &Run, psc: &Run) -> Vec<TableRow> {
    let e0 = initial_value(ctc, psc, |s| s.e0, |r| &r.series.void_ratio);
    let cn0 = initial_value(ctc, psc, |s| s.cn0, |r| &r.series.cn);
    let (pc, pp) = (peak(ctc), peak(psc));
    let short = format!(
        "n/a (PSC run ends at ε1 = {} %)",
        max_eps1(psc).map_or("?".to_string(), |e| format!("{:.2}", e * 100.0))
    );
    vec![
        TableRow::numeric(
            "void ratio e0 after isotropic compression",
            PAPER_E0,
            e0,
            "n/a",
        ),
        TableRow::numeric(
            "coordination number after isotropic compression",
            PAPER_CN0,
            cn0,
            "n/a",
        ),
        TableRow::numeric("PSC b at peak stress ratio", PAPER_B_AT_PEAK, pp.b, "n/a"),
        TableRow::numeric(
            "PSC b at ε1 = 10 %",
            PAPER_B_AT_10,
            b_at_10_percent(psc),
            &short,
        ),
        peak_order_row(pc.ratio, pp.ratio),
        TableRow::unstated("CTC peak σI/σIII", pc.ratio, 3),
        TableRow::unstated("PSC peak σI/σIII", pp.ratio, 3),
        TableRow::unstated("CTC ε1 at peak (%)", pc.eps1.map(|e| e * 100.0), 2),
        TableRow::unstated("PSC ε1 at peak (%)", pp.eps1.map(|e| e * 100.0), 2),
    ]
}

/// The paper's qualitative claim "PSC peaks higher than CTC"; `ours` is the
/// PSC − CTC peak difference, whose sign decides.
fn peak_order_row(ctc: Option<f64>, psc: Option<f64>) -> TableRow {
    let ours = match (ctc, psc) {
        (Some(c), Some(p)) => Some(p - c),
        _ => None,
    };
    let ours_text = match (ctc, psc) {
        (Some(c), Some(p)) => format!(
            "{} (PSC {p:.3} vs CTC {c:.3})",
            if p > c { "holds" } else { "does not hold" }
        ),
        _ => "n/a".to_string(),
    };
    TableRow {
        quantity: "PSC peak σI/σIII above CTC's (PSC − CTC)".to_string(),
        paper: None,
        ours,
        difference: None,
        paper_text: "holds (no numbers given)".to_string(),
        ours_text,
    }
}

/// Sentences naming each notable difference and its likeliest cause, built
/// only from the numbers measured here; `reduced` is why the runs are smaller or shorter than
/// the paper's (`conditions::reduced`), if they are.
pub fn differences(
    (ctc, psc): (&Run, &Run),
    rows: &[TableRow],
    checks: &[Check],
    reduced: Option<&str>,
) -> Vec<String> {
    let mut out = Vec::new();
    let row = |i: usize| rows.get(i).and_then(|r| r.difference.zip(r.ours));
    let e0 = row(ROW_E0);
    let cn0 = row(ROW_CN0);
    if let Some((d, ours)) = e0.filter(|(d, _)| d.abs() > E0_TOLERANCE) {
        let state = if d > 0.0 { "looser" } else { "denser" };
        out.push(format!(
            "Our isotropically compressed sample is {state} than the paper's (e0 = {ours:.3} vs {PAPER_E0}). \
             Likely cause: packing density from a different preparation (size distribution, \
             compression stages, frictionless-compression tolerance)."
        ));
    }
    if let Some((d, ours)) = cn0.filter(|(d, _)| d.abs() > CN0_TOLERANCE) {
        let consistent = matches!(e0, Some((de, _)) if de.abs() > E0_TOLERANCE && de * d < 0.0);
        out.push(format!(
            "Our initial coordination number is {} ({ours:.2} vs {PAPER_CN0}){}",
            if d > 0.0 { "higher" } else { "lower" },
            if consistent {
                ", consistent with the void-ratio difference above: likely the same preparation cause."
            } else {
                ". Likely causes: preparation, or contact stiffness and thus overlap at 100 kPa."
            }
        ));
    }
    let b_off = [row(ROW_B_PEAK), row(ROW_B_10)]
        .into_iter()
        .flatten()
        .any(|(d, _)| d.abs() > B_TOLERANCE);
    if b_off {
        let ours = |i: usize| rows.get(i).map_or("n/a", |r| r.ours_text.as_str());
        out.push(format!(
            "PSC b differs from the paper by more than {B_TOLERANCE} (at peak {} vs {PAPER_B_AT_PEAK}, \
             at ε1 = 10 % {} vs {PAPER_B_AT_10}). {}",
            ours(ROW_B_PEAK),
            ours(ROW_B_10),
            b_cause_sentence(psc, e0.is_some_and(|(d, _)| d.abs() > E0_TOLERANCE))
        ));
    }
    if let Some(r) = rows
        .get(ROW_PEAK_ORDER)
        .filter(|r| r.ours.is_some_and(|d| d <= 0.0))
    {
        out.push(format!(
            "The paper's PSC > CTC peak order is not reproduced: {}. Likely causes: sample density \
             (the plane-strain gain in strength shrinks for looser samples) or the lateral servo.",
            r.ours_text
        ));
    }
    for c in checks.iter().filter(|c| !c.holds) {
        out.push(failed_check_sentence(c, (ctc, psc), reduced));
    }
    if out.is_empty() {
        out.push(
            "No difference beyond the tolerances used here (Δe0 ≤ 0.02, ΔCN0 ≤ 0.2, Δb ≤ 0.03) \
                  and all conclusion checks hold."
                .to_string(),
        );
    }
    out
}

fn b_cause_sentence(psc: &Run, density_differs: bool) -> String {
    let leak = stats::finite_range(&psc.series.eps2).map(|(lo, hi)| lo.abs().max(hi.abs()));
    let servo = match leak {
        Some(l) if l > EPS2_LEAK => format!(
            "the ε2 = 0 servo let |ε2| reach {:.3} %, which lowers σ2 and b",
            l * 100.0
        ),
        // Three significant digits: a servo that holds ε2 to 1e-9 read "≤ 0.0000 %" at a fixed
        // four decimals, as if it were exactly zero.
        Some(l) => format!(
            "the servo held |ε2| ≤ {} %, below the {} % at which a leak would lower σ2 and b, \
             so it is an unlikely cause",
            format_number(l * 100.0),
            format_number(EPS2_LEAK * 100.0)
        ),
        None => "ε2 is not available to judge the servo".to_string(),
    };
    format!(
        "b under plane strain is set by the sample's stiffness against the ε2 = 0 constraint; \
         {servo}{}.",
        if density_differs {
            "; the packing-density difference above is the other likely cause"
        } else {
            ""
        }
    )
}

fn failed_check_sentence(c: &Check, (ctc, psc): (&Run, &Run), reduced: Option<&str>) -> String {
    let value = if c.value.is_finite() {
        format!("{:.3}", c.value)
    } else {
        "not computable".to_string()
    };
    let reach = |r: &Run| max_eps1(r).map_or("?".to_string(), |e| format!("{:.2}", e * 100.0));
    let cause = if !c.value.is_finite() {
        format!(
            "the runs are too short or lack the data (CTC to ε1 = {} %, PSC to {} %)",
            reach(ctc),
            reach(psc)
        )
    } else if let Some(why) = reduced.filter(|_| !checks::reliable_below_paper_size(&c.name)) {
        // The generic cause below blamed anisotropy or noise for what is the sample's size.
        format!(
            "this check is not converged in runs smaller or shorter than the paper's ({why}; \
             see the note above the checks)"
        )
    } else if c.name == checks::ROWE_CHECK {
        // Its threshold's rationale expects the failure; a cause here contradicted it.
        "the path itself: PSC's K is about 10 % above CTC's at 8000 spheres too, so this reading of \
         the abstract is expected to fail (see the check's threshold)"
            .to_string()
    } else if c.name.starts_with("ii") {
        "path-dependent dilation changes the density and with it the contact network; compare Fig. 4"
            .to_string()
    } else {
        "a smaller induced anisotropy or noisier series than the paper's, which depends on packing \
         density and on how closely the servo holds the boundary stresses"
            .to_string()
    };
    format!(
        "Check {} does not hold ({value} vs threshold {} {}). Likely cause: {cause}.",
        c.name,
        c.comparison.symbol(),
        c.threshold
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records;
    use crate::report::checks::tests::synthetic;

    /// A synthetic run whose summary knows only what `known` sets.
    fn run(path: records::StressPath, rows: usize, end: f64, known: fn(&mut Summary)) -> Run {
        let mut summary = Summary::unknown(path);
        known(&mut summary);
        Run {
            path,
            label: path.label().to_string(),
            dir: std::path::PathBuf::from("x"),
            series: synthetic(rows, end, path == records::StressPath::Psc),
            summary: Some(summary),
            config: None,
        }
    }

    #[test]
    fn table_uses_summary_then_falls_back_to_series() {
        let ctc = run(records::StressPath::Ctc, 200, 0.1, |s| {
            s.e0 = 0.60;
            s.cn0 = 5.5;
        });
        let psc = run(records::StressPath::Psc, 200, 0.1, |s| {
            s.peak.b = 0.35;
        });
        let rows = table(&ctc, &psc);
        assert!((rows[0].difference.unwrap() - 0.03).abs() < 1e-12);
        assert!((rows[1].ours.unwrap() - 5.5).abs() < 1e-12);
        assert!((rows[2].ours.unwrap() - 0.35).abs() < 1e-12);
        // b at 10 % from the synthetic series: 0.1 + 0.3 * hump(0.1).
        let hump = 5.0 * (-4.0f64).exp();
        assert!((rows[3].ours.unwrap() - (0.1 + 0.3 * hump)).abs() < 1e-9);
        assert!(rows[4].ours_text.starts_with("holds"));
        assert!(rows[5].paper.is_none() && rows[5].ours.is_some());
    }

    #[test]
    fn short_run_has_no_b_at_10_percent_and_no_panic() {
        let ctc = run(records::StressPath::Ctc, 3, 0.005, |_| {});
        let psc = run(records::StressPath::Psc, 3, 0.005, |_| {});
        let rows = table(&ctc, &psc);
        assert!(rows[3].ours.is_none());
        assert!(
            rows[3].ours_text.contains("0.50 %"),
            "{}",
            rows[3].ours_text
        );
        // Falls back to the first void ratio of the series (0.57 in the synthetic run).
        assert!(rows[0].difference.unwrap().abs() < 1e-12);
    }

    #[test]
    fn a_tight_servo_is_quoted_with_its_digits_and_the_leak_bound() {
        let mut psc = run(records::StressPath::Psc, 200, 0.1, |_| {});
        psc.series.eps2.iter_mut().for_each(|e| *e = 2.5e-9);
        let text = b_cause_sentence(&psc, false);
        assert!(
            text.contains("|ε2| ≤ 2.5×10⁻⁷ %") && text.contains("below the 0.01 %"),
            "{text}"
        );
    }

    fn failed(name: &str) -> Check {
        Check {
            name: name.to_string(),
            conclusion: "c".to_string(),
            measure: "m".to_string(),
            value: 2.0,
            comparison: crate::report::checks::Comparison::AtMost,
            threshold: 1.0,
            holds: false,
            detail: "d".to_string(),
            why_threshold: "w".to_string(),
        }
    }

    #[test]
    fn failed_checks_are_blamed_on_the_run_size_or_expected_where_that_is_the_cause() {
        let ctc = run(records::StressPath::Ctc, 200, 0.1, |_| {});
        let psc = run(records::StressPath::Psc, 200, 0.1, |_| {});
        let failing = [
            failed("i-b-peak"),
            failed(checks::ROWE_CHECK),
            failed("iv-ctc"),
        ];
        let rows = table(&ctc, &psc);
        let said = |reduced| differences((&ctc, &psc), &rows, &failing, reduced);
        let reduced = said(Some("N = 1000 < 8000"));
        let cause = |text: &[String], name: &str| {
            text.iter()
                .find(|t| t.starts_with(&format!("Check {name} ")))
                .cloned()
                .unwrap()
        };
        assert!(
            cause(&reduced, "i-b-peak").contains(
                "not converged in runs smaller or shorter than \
                 the paper's (N = 1000 < 8000;"
            ),
            "{reduced:?}"
        );
        assert!(
            cause(&reduced, checks::ROWE_CHECK).contains("expected to fail"),
            "{reduced:?}"
        );
        // At the paper's size b's checks get the physical causes again; the others keep theirs.
        let full = said(None);
        assert!(
            cause(&full, "i-b-peak").contains("smaller induced anisotropy"),
            "{full:?}"
        );
        assert_eq!(cause(&full, "iv-ctc"), cause(&reduced, "iv-ctc"));
        assert!(cause(&full, checks::ROWE_CHECK).contains("expected to fail"));
    }

    #[test]
    fn differences_name_density_and_peak_order() {
        let ctc = run(records::StressPath::Ctc, 200, 0.1, |s| {
            s.e0 = 0.65;
            s.cn0 = 5.0;
            s.peak.ratio = 5.0;
        });
        let psc = run(records::StressPath::Psc, 200, 0.1, |s| {
            s.peak.ratio = 4.0;
        });
        let rows = table(&ctc, &psc);
        let text = differences((&ctc, &psc), &rows, &[], None).join(" ");
        assert!(text.contains("looser"), "{text}");
        assert!(
            text.contains("consistent with the void-ratio difference"),
            "{text}"
        );
        assert!(text.contains("not reproduced"), "{text}");
    }
}

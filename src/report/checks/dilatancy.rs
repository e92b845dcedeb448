//! The abstract's dilatancy claim, read as Rowe's stress–dilatancy: one K for both paths.
use super::{Check, CheckSpec, Comparison};
use crate::records::Series;

const CONCLUSION_DILATANCY: &str =
    "The dilatancy index is independent of the stress path (the paper's abstract), read as Rowe's \
     stress–dilatancy: one K in σ1/σ3 = K (1 − dεv/dε1) for CTC and PSC.";
/// Largest relative difference of Rowe's K between the paths that counts as "independent".
pub const ROWE_K_DIFFERENCE_MAX: f64 = 0.05;
/// The check's name; it fails by design at the paper's size (see its threshold's rationale).
pub const ROWE_CHECK: &str = "abstract-rowe-k";

/// Rowe's K of a series (`measure::dilatancy::rowe_fit`: post-peak, dilating rows).
pub fn rowe_fit(s: &Series) -> Option<crate::measure::dilatancy::RoweFit> {
    crate::measure::dilatancy::rowe_fit(&s.eps1, &s.ratio, &s.di)
}

/// The rows `rowe_fit` fits K over (`measure::dilatancy::fit_rows`), for Fig. 16 to mark.
pub fn rowe_fit_rows(s: &Series) -> Vec<usize> {
    crate::measure::dilatancy::fit_rows(&s.ratio, &s.di).map_or_else(Vec::new, |f| f.1)
}

/// The abstract's claim: Rowe's K of PSC and CTC within `ROWE_K_DIFFERENCE_MAX` of each other.
pub fn dilatancy_path_independent(ctc: &Series, psc: &Series) -> Check {
    let (c, p) = (rowe_fit(ctc), rowe_fit(psc));
    let difference = c
        .zip(p)
        .map(|(c, p)| (p.k - c.k).abs() / (0.5 * (c.k + p.k)));
    let k = |f: Option<crate::measure::dilatancy::RoweFit>| {
        f.map_or_else(
            || "n/a (fewer than 3 dilating rows after the peak)".to_string(),
            |f| {
                format!(
                    "{:.3} ({} rows from ε1 = {:.2} %)",
                    f.k,
                    f.rows,
                    100.0 * f.from_eps1
                )
            },
        )
    };
    CheckSpec {
        name: ROWE_CHECK,
        conclusion: CONCLUSION_DILATANCY,
        measure: "|K_PSC − K_CTC| / mean K, K of σ1/σ3 = K D fitted through the origin over the \
                  dilating rows after the peak"
            .to_string(),
        comparison: Comparison::AtMost,
        threshold: ROWE_K_DIFFERENCE_MAX,
        why_threshold: "5 % is about twice the spread of K between seeds on one path at 8000 \
                        spheres (CTC 1.61–1.68); a review measured PSC at 1.76–1.87 there, about \
                        10 % above CTC, so the claim is expected to fail.",
    }
    .evaluate(difference, format!("K: CTC {}, PSC {}", k(c), k(p)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::checks::tests::synthetic;

    #[test]
    fn rowe_k_check_holds_for_one_k_and_fails_for_ten_percent_apart() {
        // Post-peak dilating rows with σ1/σ3 = K (1 + DI): the synthetic DI is 0.3 hump > 0.
        let with_k = |k: f64, psc_like: bool| {
            let mut s = synthetic(300, 0.1, psc_like);
            s.ratio = s.di.iter().map(|d| k * (1.0 + d)).collect();
            s.ratio[0] = 1.0;
            s
        };
        let same = dilatancy_path_independent(&with_k(1.65, false), &with_k(1.65, true));
        assert!(same.holds && same.value < 1e-12, "{same:?}");
        let apart = dilatancy_path_independent(&with_k(1.65, false), &with_k(1.82, true));
        assert!(
            !apart.holds && (apart.value - 0.17 / 1.735).abs() < 1e-9,
            "{apart:?}"
        );
        assert!(apart.detail.contains("CTC 1.650"), "{apart:?}");
    }
}

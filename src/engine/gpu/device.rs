//! Adapter choice, the wgpu device, and the compiled kernels. A device with its pipelines is built once
//! per adapter and shared by every engine opened on it, so `open` is cheap to call repeatedly.

use super::{bin, forces, integrate, neighbours, reduce};
use crate::engine::GpuPrecision;
use anyhow::{anyhow, bail, Context as _, Result};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// shaders/common.wgsl as written.
pub(super) const COMMON: &str = include_str!("../../../shaders/common.wgsl");
/// The position step and pair geometry in double-float, and its f64 twin (one of the two is
/// composed into every kernel module: `module_sources`).
pub(super) const GEOMETRY_DF: &str = include_str!("../../../shaders/geometry_df.wgsl");
pub(super) const GEOMETRY_F64: &str = include_str!("../../../shaders/geometry_f64.wgsl");

use super::bindings::{self, STORAGE_BINDINGS};

pub struct Context {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub bgl_main: wgpu::BindGroupLayout,
    pub bgl_scan: wgpu::BindGroupLayout,
    pub bgl_args: wgpu::BindGroupLayout,
    /// Every kernel, compiled once for each law's `Specialisation`: an engine of one system runs
    /// the same code as one of several (so that a system's bits cannot depend on two compilations
    /// agreeing). The paper's law is compiled at open, so that a driver's refusal shows there.
    kernels: Mutex<Vec<(Specialisation, Arc<Kernels>)>>,
    /// The pipeline layouts: groups 0 and 1, and groups 0 to 2 (`neighbours::USES_ARGS`).
    pub layouts: [wgpu::PipelineLayout; 2],
    /// The device has timestamp queries inside passes (`timing`).
    pub timestamps: bool,
    /// What the kernels were composed with: `F64` or `Df`, never `Auto` (`resolve`).
    pub precision: GpuPrecision,
}

/// Every kernel of one specialisation, by entry point.
pub type Kernels = HashMap<&'static str, wgpu::ComputePipeline>;

/// What the kernels are compiled for: the contact law's sub-model codes and whether rolling
/// resistance acts, the WGSL `override`s of shaders/common.wgsl (its twin). Constants fold the
/// law's branches that a uniform would leave in every pair's path.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Specialisation {
    normal: u32,
    tangential: u32,
    damping: u32,
    rolling: bool,
}

impl Specialisation {
    /// The paper's linear law without rolling resistance (the overrides' defaults).
    pub const PAPER: Self = Self {
        normal: 0,
        tangential: 0,
        damping: 0,
        rolling: false,
    };

    /// The codes `law` writes into the uniform (`Normal::gpu`, …); rolling where its friction
    /// (the uniform's `roll.x`) is above zero, as the kernels read it before.
    pub fn of(law: &crate::contact::ContactLaw) -> Self {
        Self {
            normal: law.normal.gpu().0,
            tangential: law.tangential.gpu().0,
            damping: law.damping.gpu().0,
            rolling: law.rolling.as_ref().is_some_and(|r| r.gpu()[0] > 0.0),
        }
    }

    fn constants(&self) -> [(&'static str, f64); 4] {
        [
            ("NORMAL_MODEL", self.normal as f64),
            ("TANGENTIAL_MODEL", self.tangential as f64),
            ("DAMPING_MODEL", self.damping as f64),
            ("ROLLING", self.rolling as u32 as f64),
        ]
    }
}

impl Context {
    /// The kernels for `spec`, compiled on first use.
    pub fn kernels(&self, spec: Specialisation) -> Result<Arc<Kernels>> {
        let mut have = self.kernels.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, k)) = have.iter().find(|(s, _)| *s == spec) {
            return Ok(k.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let k = Arc::new(pipelines(&self.device, &self.layouts, self.precision, spec));
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!(
                "building the GPU kernels for {spec:?} failed on {}: {e}",
                self.info.name
            );
        }
        have.push((spec, k.clone()));
        Ok(k)
    }

    /// Byte stride between per-step parameter blocks bound with dynamic offsets.
    /// Bytes between two parameter blocks (dynamic offsets): a block, rounded up to the
    /// adapter's offset alignment.
    pub fn uniform_stride(&self) -> u64 {
        let a = (self.limits.min_uniform_buffer_offset_alignment as u64).max(256);
        (std::mem::size_of::<super::layout::StepParams>() as u64).div_ceil(a) * a
    }

    pub fn describe(&self) -> String {
        let i = &self.info;
        let mut s = format!(
            "{} ({:?}, {:?}, driver {}",
            i.name, i.backend, i.device_type, i.driver
        );
        if !i.driver_info.is_empty() {
            s += &format!(" {}", i.driver_info);
        }
        s + &format!("; {})", precision_words(self.precision))
    }
}

fn instance() -> &'static wgpu::Instance {
    static INSTANCE: OnceLock<wgpu::Instance> = OnceLock::new();
    INSTANCE.get_or_init(|| {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // wgpu validates every indirect dispatch with an extra dispatch and barriers, in release
        // builds too. The engine's indirect arguments are bounded by construction (per-particle
        // grids are fixed at open and checked against the adapter's limit in `Buffers::new`,
        // pair grids are clamped to `P.pair_x` across), so that check buys nothing here.
        // WGPU_VALIDATION_INDIRECT_CALL=1 turns it back on.
        if std::env::var_os("WGPU_VALIDATION_INDIRECT_CALL").is_none() {
            desc.flags
                .remove(wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL);
        }
        wgpu::Instance::new(desc)
    })
}

pub fn adapters() -> Vec<wgpu::Adapter> {
    pollster::block_on(instance().enumerate_adapters(wgpu::Backends::PRIMARY))
}

pub fn describe_adapter(a: &wgpu::Adapter) -> String {
    let i = a.get_info();
    format!(
        "{} ({:?}, {:?}, driver {} {})",
        i.name, i.backend, i.device_type, i.driver, i.driver_info
    )
}

/// How a device description (the run log, summary.json, `triax devices`) says a resolved
/// precision.
fn precision_words(p: GpuPrecision) -> &'static str {
    match p {
        GpuPrecision::F64 => "pair geometry in f64",
        _ => "pair geometry in double-float",
    }
}

/// The precisions an engine can run on `a`, and what auto picks there (`triax devices`).
pub fn describe_precisions(a: &wgpu::Adapter) -> String {
    if has_f64(a) {
        "precisions: f64, df (auto: f64)".into()
    } else {
        "precisions: df (auto: df); f64 needs SHADER_F64, which this adapter lacks".into()
    }
}

fn has_f64(a: &wgpu::Adapter) -> bool {
    a.features().contains(wgpu::Features::SHADER_F64)
}

/// The precision `want` on the adapter `name`, which has SHADER_F64 or not (`f64`): auto is f64
/// where the adapter has it; f64 on an adapter without it is refused, naming the adapter and the
/// remedy.
pub fn resolve(name: &str, f64: bool, want: GpuPrecision) -> Result<GpuPrecision> {
    Ok(match want {
        GpuPrecision::Auto if f64 => GpuPrecision::F64,
        GpuPrecision::Auto | GpuPrecision::Df => GpuPrecision::Df,
        GpuPrecision::F64 if f64 => GpuPrecision::F64,
        GpuPrecision::F64 => bail!(
            "--gpu-precision f64: adapter {name} has no SHADER_F64 (native f64 in shaders); use \
             --gpu-precision df or auto (double-float there), or another adapter (`triax devices` \
             lists which precisions each can run)"
        ),
    })
}

/// The optional features the engine can use, as `triax devices` says them.
pub fn describe_features(a: &wgpu::Adapter) -> String {
    let f = a.features();
    let yes = |x: wgpu::Features| if f.contains(x) { "yes" } else { "no" };
    format!(
        "features: shader f64 {}, timestamp queries {} (inside passes {})",
        yes(wgpu::Features::SHADER_F64),
        yes(wgpu::Features::TIMESTAMP_QUERY),
        yes(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES)
    )
}

pub fn is_real(a: &wgpu::Adapter) -> bool {
    !matches!(a.get_info().device_type, wgpu::DeviceType::Cpu)
}

/// The adapter whose name contains `filter` (case-insensitive), or without a filter the first real GPU
/// (discrete before integrated before virtual): a software rasteriser is used only when asked by name.
fn choose(filter: Option<&str>) -> Result<wgpu::Adapter> {
    let all = adapters();
    let seen = || {
        if all.is_empty() {
            "none".to_string()
        } else {
            all.iter()
                .map(describe_adapter)
                .collect::<Vec<_>>()
                .join("; ")
        }
    };
    match filter {
        Some(f) => {
            let f = f.to_lowercase();
            all.iter()
                .find(|a| a.get_info().name.to_lowercase().contains(&f))
                .cloned()
                .ok_or_else(|| {
                    anyhow!("no GPU adapter named like {f:?}; adapters seen: {}", seen())
                })
        }
        None => {
            let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
                wgpu::DeviceType::DiscreteGpu => 0,
                wgpu::DeviceType::IntegratedGpu => 1,
                wgpu::DeviceType::VirtualGpu => 2,
                _ => 3,
            };
            all.iter()
                .filter(|a| is_real(a))
                .min_by_key(|a| rank(a))
                .cloned()
                .ok_or_else(|| {
                    anyhow!(
                        "no hardware GPU adapter found (adapters seen: {}); use --backend cpu, or name a \
                         software adapter with TRIAX_ADAPTER=llvmpipe",
                        seen()
                    )
                })
        }
    }
}

/// The shared device for the adapter `filter` selects, its kernels in the precision `want`
/// resolves to there.
pub fn context(filter: Option<&str>, want: GpuPrecision) -> Result<Arc<Context>> {
    type Cache = Vec<((String, GpuPrecision), Arc<Context>)>;
    static CACHE: Mutex<Cache> = Mutex::new(Vec::new());
    let key = (filter.map(str::to_lowercase).unwrap_or_default(), want);
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, c)) = cache.iter().find(|(k, _)| *k == key) {
        return Ok(c.clone());
    }
    use crate::error::{Class, ResultExt};
    let ctx = Arc::new(build(choose(filter).class(Class::NoDevice)?, want).class(Class::NoDevice)?);
    cache.push((key, ctx.clone()));
    Ok(ctx)
}

/// The limits the engine asks of an adapter that offers `have`: its storage bindings, and the
/// largest binding and buffer it offers; the defaults otherwise (65 535 workgroups per dimension).
pub fn granted(have: &wgpu::Limits) -> wgpu::Limits {
    wgpu::Limits {
        max_storage_buffers_per_shader_stage: STORAGE_BINDINGS,
        max_storage_buffer_binding_size: have.max_storage_buffer_binding_size,
        max_buffer_size: have.max_buffer_size,
        ..wgpu::Limits::default()
    }
}

fn build(adapter: wgpu::Adapter, want: GpuPrecision) -> Result<Context> {
    let info = adapter.get_info();
    let precision = resolve(&info.name, has_f64(&adapter), want)?;
    let have = adapter.limits();
    if have.max_storage_buffers_per_shader_stage < STORAGE_BINDINGS {
        bail!(
            "adapter {} offers {} storage buffers per shader stage; the GPU engine needs {}",
            info.name,
            have.max_storage_buffers_per_shader_stage,
            STORAGE_BINDINGS
        );
    }
    let limits = granted(&have);
    let stamps = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES;
    let timestamps = adapter.features().contains(stamps);
    let mut required_features = wgpu::Features::empty();
    if timestamps {
        required_features |= stamps;
    }
    if precision == GpuPrecision::F64 {
        required_features |= wgpu::Features::SHADER_F64;
    }
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("triax"),
        required_features,
        required_limits: limits.clone(),
        experimental_features: Default::default(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: Default::default(),
    }))
    .with_context(|| format!("could not open a device on {}", info.name))?;

    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let [bgl_main, bgl_scan, bgl_args] = bindings::layouts(&device);
    let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
        device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: groups,
            immediate_size: 0,
        })
    };
    let layout_main = layout(&[Some(&bgl_main), Some(&bgl_scan)]);
    let layout_args = layout(&[Some(&bgl_main), Some(&bgl_scan), Some(&bgl_args)]);

    let layouts = [layout_main, layout_args];
    let paper = pipelines(&device, &layouts, precision, Specialisation::PAPER);
    if let Some(e) = pollster::block_on(scope.pop()) {
        bail!("building the GPU kernels failed on {}: {e}", info.name);
    }
    Ok(Context {
        device,
        queue,
        info,
        limits,
        bgl_main,
        bgl_scan,
        bgl_args,
        kernels: Mutex::new(vec![(Specialisation::PAPER, Arc::new(paper))]),
        layouts,
        timestamps,
        precision,
    })
}

/// Every kernel, by entry point, compiled for `spec`.
fn pipelines(
    device: &wgpu::Device,
    [layout_main, layout_args]: &[wgpu::PipelineLayout; 2],
    precision: GpuPrecision,
    spec: Specialisation,
) -> Kernels {
    let constants = spec.constants();
    let mut pipelines = HashMap::new();
    for (name, src, entries) in module_sources(precision) {
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        };
        // SAFETY: the kernels are this crate's, not a user's, and the host proves what naga's
        // runtime checks would guard (docs/gpu.md, "Trusted kernels"): every buffer is sized
        // from the layout its indices are computed from (`buffers::Layout`, refused at open
        // beyond the adapter's limits); a list that would exceed the capacity halts the engine
        // (HALT_OVERFLOW) before it is filled, and nb_fill writes no more than its first pass
        // sized; the system index is the dispatch's z < MAX_SYSTEMS; every loop runs to a count
        // read from a buffer or to a constant; every integer divisor is a constant, the grid's
        // width or a cell count (each ≥ 1). Storage accesses stay bounds-checked by the driver
        // where it has Vulkan's robust buffer access, which wgpu turns on.
        let module = unsafe {
            device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked())
        };
        for &entry in entries {
            let layout = if neighbours::USES_ARGS.contains(&entry) {
                layout_args
            } else {
                layout_main
            };
            let p = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    ..Default::default()
                },
                cache: None,
            });
            pipelines.insert(entry, p);
        }
    }
    pipelines
}

/// `common_source_for` the double-float geometry (the struct layout test reflects it).
#[cfg(test)]
pub(super) fn common_source() -> String {
    common_source_for(GpuPrecision::Df)
}

/// What every kernel module starts with: the generated constants and bindings, then
/// shaders/common.wgsl and the geometry of the precision `p` (`Df` or `F64`).
pub(super) fn common_source_for(p: GpuPrecision) -> String {
    let geometry = match p {
        GpuPrecision::F64 => GEOMETRY_F64,
        _ => GEOMETRY_DF,
    };
    common_source_with(&format!("{COMMON}\n{geometry}"))
}

/// The double-float text the canary runs and its pins are counted in: shaders/common.wgsl and
/// shaders/geometry_df.wgsl.
pub(super) fn df_text() -> String {
    format!("{COMMON}\n{GEOMETRY_DF}")
}

/// The generated constants and bindings, then `common` (shaders/common.wgsl and a geometry, or
/// the canary's `df_text` with a pin removed).
pub(super) fn common_source_with(common: &str) -> String {
    format!(
        "{}\n{}\n{common}",
        super::shared::prelude(),
        bindings::wgsl()
    )
}

/// The kernels of a WGSL file: the functions declared on the line after each `@compute`, in
/// the order of the file (so that no list beside the file can miss or misname one).
pub(super) fn entry_points(source: &'static str) -> Vec<&'static str> {
    let mut lines = source.lines();
    let mut out = Vec::new();
    while let Some(line) = lines.next() {
        if line.starts_with("@compute") {
            let head = lines.next().and_then(|l| l.strip_prefix("fn "));
            out.extend(head.and_then(|h| h.split('(').next()));
        }
    }
    out
}

/// Each kernel module's name, full WGSL source (the generated constants and bindings,
/// shaders/common.wgsl, its own files) and entry points.
pub(super) fn module_sources(
    p: GpuPrecision,
) -> [(&'static str, String, &'static [&'static str]); 5] {
    let head = common_source_for(p);
    [
        ("bin", format!("{head}\n{}", bin::SOURCE), &bin::ENTRIES),
        (
            "neighbours",
            format!("{head}\n{}\n{}", bin::SOURCE, neighbours::SOURCE),
            &neighbours::ENTRIES,
        ),
        (
            "forces",
            format!("{head}\n{}\n{}", forces::LAW, forces::SOURCE),
            &forces::ENTRIES,
        ),
        (
            "integrate",
            format!("{head}\n{}", integrate::SOURCE),
            &integrate::ENTRIES,
        ),
        // The reductions call the law's energy and stiffness (shaders/contact.wgsl).
        (
            "reduce",
            format!("{head}\n{}\n{}", forces::LAW, reduce::SOURCE),
            &reduce::ENTRIES,
        ),
    ]
}

/// Every WGSL file as written (without the generated prelude), by name.
#[cfg(test)]
pub(super) fn kernel_files() -> [(&'static str, &'static str); 10] {
    [
        ("canary.wgsl", super::canary::SOURCE),
        ("common.wgsl", COMMON),
        ("geometry_df.wgsl", GEOMETRY_DF),
        ("geometry_f64.wgsl", GEOMETRY_F64),
        ("bin.wgsl", bin::SOURCE),
        ("neighbours.wgsl", neighbours::SOURCE),
        ("contact.wgsl", forces::LAW),
        ("forces.wgsl", forces::SOURCE),
        ("integrate.wgsl", integrate::SOURCE),
        ("reduce.wgsl", reduce::SOURCE),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MaterialConfig;
    use crate::contact::{normal::NormalModel, rolling::RollingModel, ContactLaw};
    use crate::testing::assert_holds;
    use GpuPrecision::{Auto, Df, F64};

    #[test]
    fn every_compute_function_of_a_kernel_file_is_an_entry_point() {
        let text =
            "@compute @workgroup_size(WG)\nfn first(@builtin(workgroup_id) w: vec3<u32>) {\n}\n\
                    fn helper() {\n}\n@compute @workgroup_size(1)\nfn second() {\n}\n";
        assert_eq!(entry_points(text), ["first", "second"]);
        for (file, src) in kernel_files() {
            let kernels = src.matches("@compute").count();
            assert_eq!(entry_points(src).len(), kernels, "{file}");
        }
        assert!(neighbours::ENTRIES.contains(&"nb_rev_sort"));
    }

    #[test]
    fn the_kernels_overrides_are_the_specialisations_constants_with_the_papers_defaults() {
        let module = naga::front::wgsl::parse_str(&common_source()).expect("common.wgsl parses");
        let mut declared: Vec<String> = module
            .overrides
            .iter()
            .filter_map(|(_, o)| o.name.clone())
            .collect();
        declared.sort();
        let paper = Specialisation::PAPER.constants();
        let mut ours: Vec<String> = paper.iter().map(|(n, _)| n.to_string()).collect();
        ours.sort();
        assert_eq!(declared, ours);
        assert!(paper.iter().all(|&(_, v)| v == 0.0));
        let paper_models = [
            "NORMAL_MODEL: u32 = 0u",
            "TANGENTIAL_MODEL: u32 = 0u",
            "DAMPING_MODEL: u32 = 0u",
            "ROLLING: bool = false",
        ];
        assert_holds(COMMON, &paper_models);
    }

    #[test]
    fn a_law_is_specialised_by_its_sub_model_codes_and_its_rolling() {
        let law = |m: &MaterialConfig| Specialisation::of(&ContactLaw::new(m, 0.5).unwrap());
        let paper = MaterialConfig::default();
        assert_eq!(law(&paper), Specialisation::PAPER);
        let hertz = MaterialConfig {
            normal: NormalModel::Hertz,
            young_modulus: Some(10e9),
            poisson_ratio: Some(0.25),
            ..paper.clone()
        };
        assert_eq!(law(&hertz).constants()[0], ("NORMAL_MODEL", 1.0));
        let rolling = |mu| MaterialConfig {
            rolling: RollingModel::Epsd,
            rolling_friction: mu,
            ..paper.clone()
        };
        assert_eq!(law(&rolling(0.1)).constants()[3], ("ROLLING", 1.0));
    }

    #[test]
    fn auto_is_f64_where_the_adapter_has_it_and_f64_elsewhere_is_refused() {
        let got = |f64, want| resolve("card", f64, want).ok();
        assert_eq!(got(true, Auto), Some(F64));
        assert_eq!(got(false, Auto), Some(Df));
        assert_eq!(got(true, Df), Some(Df));
        assert_eq!(got(false, Df), Some(Df));
        assert_eq!(got(true, F64), Some(F64));
        let e = resolve("card", false, F64).unwrap_err().to_string();
        assert_holds(&e, &["card", "SHADER_F64", "--gpu-precision df"]);
    }
}

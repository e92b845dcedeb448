//! Recording kernels into a compute pass: one parameter block per step (dynamic offset), direct
//! dispatches for the single-workgroup control kernels and indirect ones for everything whose size the
//! GPU decides.

use super::buffers::Buffers;
use super::device::{Context, Kernels};
use super::timing::Stamps;

pub struct Recorder<'a, 'p, 't> {
    pub pass: &'a mut wgpu::ComputePass<'p>,
    pub ctx: &'a Context,
    /// The engine's kernels (its law's `Specialisation`).
    pub kernels: &'a Kernels,
    pub b: &'a Buffers,
    /// Dispatches recorded (direct and indirect), for `Engine::counters`.
    pub dispatches: u64,
    /// The engine runs FIRE (its decision is a dispatch of its own).
    pub fire: bool,
    /// Timestamps after each dispatch, when the engine times its kernels (`timing`).
    pub stamps: Option<Stamps<'t>>,
}

impl Recorder<'_, '_, '_> {
    /// Bind what stays bound through the pass: the first scan selector and the indirect
    /// arguments (bind groups persist across pipelines, so a step rebinds group 0 alone).
    pub fn begin(&mut self) {
        self.scan_sel(0);
        self.pass.set_bind_group(2, &self.b.g_args, &[]);
    }

    /// Bind the parameter block `slot` for the kernels that follow: one bind group a step.
    pub fn params(&mut self, slot: usize) {
        let stride = self.ctx.uniform_stride();
        self.pass
            .set_bind_group(0, &self.b.g_main, &[(slot as u64 * stride) as u32]);
    }

    pub fn scan_sel(&mut self, sel: usize) {
        let stride = self.ctx.uniform_stride();
        self.pass
            .set_bind_group(1, &self.b.g_scan, &[(sel as u64 * stride) as u32]);
    }

    /// One of the control kernels that loop over the systems themselves (nb_decide, nb_finish).
    pub fn control(&mut self, name: &str) {
        self.pass.set_pipeline(&self.kernels[name]);
        self.pass.dispatch_workgroups(1, 1, 1);
        self.done(name);
    }

    /// `groups` workgroups for every system (the system is the z index).
    pub fn direct(&mut self, name: &str, groups: u32) {
        self.pass.set_pipeline(&self.kernels[name]);
        self.pass.dispatch_workgroups(groups, 1, self.b.nsys);
        self.done(name);
    }

    /// Dispatch `groups` workgroups of a per-particle kernel on the 2-D grid of the pair kernels
    /// (`pair_x` across; see `pair_index` in shaders/common.wgsl).
    pub fn direct_grid(&mut self, name: &str, groups: u32) {
        let x = self.b.lay.pair_x;
        self.pass.set_pipeline(&self.kernels[name]);
        self.pass
            .dispatch_workgroups(groups.min(x), groups.div_ceil(x), self.b.nsys);
        self.done(name);
    }

    /// Dispatch with the workgroup count in argument class `class` (see `shared::ARGS_*`).
    pub fn indirect(&mut self, name: &str, class: u32) {
        self.pass.set_pipeline(&self.kernels[name]);
        self.pass
            .dispatch_workgroups_indirect(&self.b.args, class as u64 * 12);
        self.done(name);
    }

    /// A dispatch of `name` was recorded: count it, and stamp it when timing.
    fn done(&mut self, name: &str) {
        self.dispatches += 1;
        if let Some(s) = &mut self.stamps {
            s.stamp(self.pass, name);
        }
    }
}

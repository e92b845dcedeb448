//! The vector unit the engine's passes run on, decided once per engine and passed to each pass
//! (instead of each pass asking the CPU again), so that a test can run every unit on one input.

/// Which variant of the force pass, the particle pass and the readings runs. Every unit gives
/// the same bits (the same operations lane by lane, no fused multiply-add formed on any), so
/// results do not depend on the CPU: `every_vector_unit_gives_the_same_bits` holds them to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum VectorUnit {
    /// Any CPU: the loops over lanes as the compiler vectorises them for the build's target.
    Portable,
    /// x86-64 with AVX2: explicit loads and transposes of four f64 (`lanes.rs`).
    Avx2,
}

impl VectorUnit {
    /// The units this CPU has, narrowest first (the portable one everywhere).
    pub(super) fn here() -> Vec<VectorUnit> {
        let mut units = vec![VectorUnit::Portable];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            units.push(VectorUnit::Avx2);
        }
        units
    }

    /// The widest unit this CPU has: the one an engine runs on.
    pub(super) fn widest() -> VectorUnit {
        *Self::here()
            .last()
            .expect("the portable unit is everywhere")
    }

    /// Whether the AVX2 variants may run: a unit other than `Portable` is held only where the
    /// CPU has it (`here`), which is what makes calling them sound.
    pub(super) fn avx2(self) -> bool {
        self == VectorUnit::Avx2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_widest_unit_is_one_this_cpu_has_and_portable_is_always_there() {
        let units = VectorUnit::here();
        assert_eq!(units[0], VectorUnit::Portable);
        assert!(units.contains(&VectorUnit::widest()));
        #[cfg(target_arch = "x86_64")]
        assert_eq!(
            VectorUnit::widest().avx2(),
            std::arch::is_x86_feature_detected!("avx2")
        );
    }
}

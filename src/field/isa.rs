//! The instruction set the CPU backend's kernels run with: the best the
//! CPU has (AVX-512F, AVX2, or portable code), detected at run time, capped
//! by the environment variable `COVSIM_ISA`. Every choice gives the same
//! bits; the kernels' `unsafe` dispatch rests on an [`Isa`] only ever naming
//! instructions the CPU has.

use crate::error::Error;

/// The environment variable that caps the CPU backend's instruction set
/// ([`Isa::from_env`]).
pub const ISA_ENV: &str = "COVSIM_ISA";

/// The instruction sets the kernels are built for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum IsaKind {
    /// Portable code (SSE2 on x86-64).
    Plain,
    /// AVX2 (4 lanes of f64).
    Avx2,
    /// AVX-512F (8 lanes of f64).
    Avx512,
}

/// The one dispatch of a kernel over the instruction sets: `isa_dispatch!(isa,
/// fn(a: A, b: B) -> R => plain, avx2, avx512)` compiles the kernel once per
/// set, each a `#[target_feature]` copy calling its expression (`avx2`,
/// `avx512`; usually one generic or `#[inline(always)]` body, instantiated
/// for that set) with the arguments `a, b` (variables of those names at the
/// call site), and calls the copy `isa` names; `plain` is called as it is.
/// `isa_dispatch!(isa, fn(…) -> R => body)` uses one body for all three.
///
/// The `unsafe` call is sound because an [`Isa`] only ever names
/// instructions the CPU has (it comes from [`Isa::detect`] or
/// [`Isa::available`]). Every kernel of the CPU backend dispatches through
/// here, and `field/cpu/tests.rs` checks that every set gives the same bits.
macro_rules! isa_dispatch {
    ($isa:expr, fn($($a:ident: $t:ty),* $(,)?) $(-> $ret:ty)? => $body:expr) => {
        $crate::field::isa::isa_dispatch!($isa, fn($($a: $t),*) $(-> $ret)? => $body, $body, $body)
    };
    ($isa:expr, fn($($a:ident: $t:ty),* $(,)?) $(-> $ret:ty)? => $plain:expr, $avx2:expr, $avx512:expr) => {{
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn on_avx2($($a: $t),*) $(-> $ret)? {
            $avx2($($a),*)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        fn on_avx512($($a: $t),*) $(-> $ret)? {
            $avx512($($a),*)
        }
        match $isa.kind() {
            // SAFETY: an `Isa` only comes from `Isa::detect` or
            // `Isa::available`, which check that the CPU has the feature.
            #[cfg(target_arch = "x86_64")]
            $crate::field::isa::IsaKind::Avx2 => unsafe { on_avx2($($a),*) },
            #[cfg(target_arch = "x86_64")]
            $crate::field::isa::IsaKind::Avx512 => unsafe { on_avx512($($a),*) },
            _ => $plain($($a),*),
        }
    }};
}
pub(crate) use isa_dispatch;

/// An instruction set this CPU has, for the kernels to run with. Opaque: the
/// only values are those of [`Isa::detect`] and [`Isa::available`] (which
/// [`Isa::from_env`] and [`Isa::named`] choose among), which check the CPU, so safe code cannot ask a kernel for an instruction the
/// CPU lacks (the kernels' `unsafe` dispatch rests on that):
///
/// ```compile_fail
/// // The variants are private to the crate: no `Isa` can be made by hand.
/// let isa = covsim::field::isa::Isa(covsim::field::isa::IsaKind::Avx512);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Isa(IsaKind);

impl Isa {
    /// The best instruction set this CPU has.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa(IsaKind::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa(IsaKind::Avx2);
            }
        }
        Isa(IsaKind::Plain)
    }

    /// The instruction set the CPU backend runs with: the best this CPU
    /// has, capped by the environment variable [`ISA_ENV`] where it is set
    /// (`plain`, `avx2` or `avx512`), so that a machine can time or check the
    /// kernels a CPU without its best instructions would run. Every choice
    /// gives the same bits.
    ///
    /// Errors ([`Error::Argument`], bad input): a value that names no
    /// instruction set, or one this CPU lacks.
    pub fn from_env() -> Result<Isa, Error> {
        match std::env::var(ISA_ENV) {
            Err(std::env::VarError::NotPresent) => Ok(Isa::detect()),
            Ok(v) if v.is_empty() => Ok(Isa::detect()),
            Ok(v) => Isa::named(&v),
            Err(std::env::VarError::NotUnicode(_)) => Err(Error::Argument {
                arg: ISA_ENV.into(),
                msg: "not valid UTF-8; expected plain, avx2 or avx512".into(),
            }),
        }
    }

    /// The instruction set called `name` ([`Isa::name`]), if this CPU has it.
    pub fn named(name: &str) -> Result<Isa, Error> {
        let kind = match name.trim().to_ascii_lowercase().as_str() {
            "plain" => IsaKind::Plain,
            "avx2" => IsaKind::Avx2,
            "avx512" => IsaKind::Avx512,
            other => {
                return Err(Error::Argument {
                    arg: ISA_ENV.into(),
                    msg: format!("`{other}` is no instruction set; expected plain, avx2 or avx512"),
                })
            }
        };
        let all = Isa::available();
        all.iter().copied().find(|i| i.0 == kind).ok_or_else(|| {
            let names: Vec<&str> = all.iter().map(|i| i.name()).collect();
            Error::Argument {
                arg: ISA_ENV.into(),
                msg: format!(
                    "this CPU lacks {}; it can run {}",
                    Isa(kind).name(),
                    names.join(", ")
                ),
            }
        })
    }

    /// Every instruction set this CPU can run (for tests comparing them).
    pub fn available() -> Vec<Isa> {
        let best = Isa::detect().0;
        [IsaKind::Plain, IsaKind::Avx2, IsaKind::Avx512]
            .into_iter()
            .filter(|&i| match best {
                IsaKind::Plain => i == IsaKind::Plain,
                IsaKind::Avx2 => i != IsaKind::Avx512,
                IsaKind::Avx512 => true,
            })
            .map(Isa)
            .collect()
    }

    /// Lower-case name (`avx512`, `avx2`, `plain`).
    pub fn name(self) -> &'static str {
        match self.0 {
            IsaKind::Plain => "plain",
            IsaKind::Avx2 => "avx2",
            IsaKind::Avx512 => "avx512",
        }
    }

    /// Which build of a kernel to run.
    #[inline]
    pub(crate) fn kind(self) -> IsaKind {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_obtainable_isa_runs_on_this_cpu() {
        let all = Isa::available();
        assert!(all.contains(&Isa::detect()) && all.contains(&Isa(IsaKind::Plain)));
        for isa in all {
            #[cfg(target_arch = "x86_64")]
            match isa.kind() {
                IsaKind::Avx512 => assert!(std::arch::is_x86_feature_detected!("avx512f")),
                IsaKind::Avx2 => assert!(std::arch::is_x86_feature_detected!("avx2")),
                IsaKind::Plain => {}
            }
            #[cfg(not(target_arch = "x86_64"))]
            assert_eq!(isa.kind(), IsaKind::Plain);
            assert_eq!(Isa::named(isa.name()).unwrap(), isa);
        }
        let e = Isa::named("avx1024").unwrap_err().to_string();
        assert!(e.contains("COVSIM_ISA") && e.contains("avx1024"), "{e}");
    }
}

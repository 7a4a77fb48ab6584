//! Checks `runtime-dsp`'s inline-assembly kernel on the Cortex-M4 against
//! its portable twin: `gather_pairs` (and `gather_quads`, two of it) and
//! `gather_pairs_portably` on the same pseudo-random points (cells of four arbitrary bytes, weights up to
//! `i32::MAX`, gathered terms that wrap, every length of `ys` from 0 to
//! 40), compared field by field. It prints the number of cases and exits
//! with success, or with failure at the first difference.
//!
//! `cargo run --release -p firmware-mps2-an386 --target
//! thumbv7em-none-eabihf --example kernels` (the QEMU tests run it).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(target_os = "none")]
mod target {
    use cortex_m_rt::entry;
    use cortex_m_semihosting::{debug, hprintln};
    use runtime_dsp::{Gathering, gather_pairs, gather_pairs_portably, gather_quads};

    /// Cases per length of `ys`.
    const ROUNDS: usize = 25;
    /// The longest `ys`.
    const LONGEST: usize = 40;

    /// xorshift32: the same sequence on every run.
    struct Draws(u32);

    impl Draws {
        fn next(&mut self) -> u32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 17;
            self.0 ^= self.0 << 5;
            self.0
        }

        fn point(&mut self) -> Gathering {
            Gathering {
                cell: self.next(),
                weight: self.next() >> 1,
                gathered: self.next(),
            }
        }
    }

    /// Exits with failure, naming `kernel`, unless its results were the
    /// twin's (`equal`) at `len` points of ys.
    fn same(kernel: &str, equal: bool, len: usize) {
        if !equal {
            hprintln!(
                "kernels: {} differs from its twin at {} points of ys",
                kernel,
                len
            );
            exit(debug::EXIT_FAILURE);
        }
    }

    fn exit(code: debug::ExitStatus) -> ! {
        debug::exit(code);
        loop {
            cortex_m::asm::bkpt();
        }
    }

    #[entry]
    fn main() -> ! {
        let mut draws = Draws(0x2545_f491);
        let table: [u32; 1024] = core::array::from_fn(|_| draws.next() >> 1);
        let mut cases = 0u32;
        for len in 0..=LONGEST {
            for _ in 0..ROUNDS {
                let mut xs = [draws.point(), draws.point()];
                let mut ys = [Gathering::default(); LONGEST];
                for y in ys.iter_mut().take(len) {
                    *y = draws.point();
                }
                let (mut want_xs, mut want_ys) = (xs, ys);
                let (ys, want_ys) = (&mut ys[..len], &mut want_ys[..len]);
                gather_pairs(&mut xs, ys, &table);
                gather_pairs_portably(&mut want_xs, want_ys, &table);
                same("gather_pairs", xs == want_xs && ys == want_ys, len);
                let mut quad = [xs[0], xs[1], draws.point(), draws.point()];
                let mut want_quad = quad;
                gather_quads(&mut quad, ys, &table);
                for half in want_quad.as_chunks_mut::<2>().0 {
                    gather_pairs_portably(half, want_ys, &table);
                }
                same("gather_quads", quad == want_quad && ys == want_ys, len);
                cases += 1;
            }
        }
        hprintln!(
            "kernels: gather_pairs and gather_quads equal their twin in {} cases",
            cases
        );
        exit(debug::EXIT_SUCCESS)
    }

    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo) -> ! {
        hprintln!("kernels: panic: {}", info);
        exit(debug::EXIT_FAILURE)
    }
}

#[cfg(not(target_os = "none"))]
fn main() -> std::process::ExitCode {
    eprintln!("the kernels example is bare-metal: build it with --target thumbv7em-none-eabihf");
    std::process::ExitCode::from(2)
}

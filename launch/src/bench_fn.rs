//! `swarm bench-fn` and `swarm bench-fn-table`'s command lines
//! (`study::function_runs`: one optimiser run on a noisy benchmark
//! function, sections 3.4 and 10.2, and the comparison table of the five
//! algorithms over noise models and seeds).

use study::function_runs::{OneRun, Table};

/// `swarm bench-fn`, to stdout.
pub fn run(args: &OneRun) -> anyhow::Result<()> {
    args.run_to(&mut std::io::stdout().lock())?;
    Ok(())
}

/// `swarm bench-fn-table`, the table to stdout and progress to stderr.
pub fn run_table(args: &Table) -> anyhow::Result<()> {
    args.run_to(&mut std::io::stdout().lock(), true)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use agent::noisy_functions::{Function, Noise};
    use agent::optim::AlgorithmKind;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct One {
        #[command(flatten)]
        args: OneRun,
    }

    #[derive(Parser, Debug)]
    struct TableLine {
        #[command(flatten)]
        args: Table,
    }

    fn parse(line: &str) -> Result<OneRun, String> {
        One::try_parse_from(std::iter::once("bench-fn").chain(line.split_whitespace()))
            .map(|o| o.args)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn arguments_and_their_errors() {
        let a = parse(
            "--function rosenbrock --dim 10 --noise bernoulli:0.01:-0.5 --algorithm ocbad --evaluations 500 --seed 3",
        )
        .unwrap();
        assert_eq!(a.function, Function::Rosenbrock);
        assert_eq!(a.noise, Noise::Bernoulli { p: 0.01, amplitude: -0.5 });
        assert_eq!((a.algorithm, a.evaluations, a.seed, a.dim), (AlgorithmKind::OcbaD, 500, 3, 10));
        let e = parse("--function sphere --noise gauss:x").unwrap_err();
        assert!(e.contains("invalid noise 'gauss:x': sigma must be a number"), "{e}");
        let e = parse("--function circle").unwrap_err();
        assert!(e.contains("unknown function 'circle'"), "{e}");
        let e = parse("--function sphere --algorithm best").unwrap_err();
        assert!(e.contains("unknown algorithm 'best' (expected std, rep, pbest, ocbac or ocbad)"), "{e}");
        let t = TableLine::try_parse_from(["t"]).unwrap().args;
        assert_eq!(t.functions, vec![Function::Sphere, Function::Rosenbrock]);
        assert_eq!(t.noises.len(), 8);
        assert_eq!(t.algorithms, AlgorithmKind::ALL.to_vec());
    }
}

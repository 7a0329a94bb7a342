//! The group interface as a robot uses it: which particles it holds, what it
//! asks, what it sends to whom, and what it refuses.

use agent::optim::{
    Algorithm, AlgorithmKind, DeliverError, Group, OptimizerConfig, PsoConfig, TellError, build_groups,
};
use protocol::{CandidateId, CandidateStats, NeighbourUpdate, Stats};

fn config(kind: AlgorithmKind) -> OptimizerConfig {
    let pso = PsoConfig { dimension: 3, population: 10, iterations: Some(3), ..PsoConfig::table_11_1() };
    OptimizerConfig::new(pso, kind.thesis_default())
}

#[test]
fn particles_are_dealt_round_robin() {
    let groups = build_groups(&config(AlgorithmKind::Std), 1, 4).unwrap();
    let held: Vec<Vec<u32>> = groups.iter().map(Group::particles).collect();
    assert_eq!(held, vec![vec![0, 4, 8], vec![1, 5, 9], vec![2, 6], vec![3, 7]]);
    // More robots than particles: the extra robots hold nothing and are done.
    let groups = build_groups(&config(AlgorithmKind::Std), 1, 12).unwrap();
    assert!(groups[11].particles().is_empty() && groups[11].done() && groups[11].requests().is_empty());
    // ocbaC is centralised: one machine with everybody.
    let groups = build_groups(&config(AlgorithmKind::OcbaC), 1, 4).unwrap();
    assert_eq!(groups.len(), 1);
    assert!(groups[0].is_central());
    assert_eq!(groups[0].particles(), (0..10).collect::<Vec<_>>());
    let other = Group::new(&config(AlgorithmKind::OcbaC), 1, 2, 4).unwrap();
    assert!(other.particles().is_empty() && other.done());
}

#[test]
fn requests_are_canonical_and_updates_go_to_ring_neighbours_elsewhere() {
    let mut g = Group::new(&config(AlgorithmKind::OcbaD), 1, 0, 2).unwrap();
    let requests = g.requests();
    // ocbaD starts with n0 = 2 samples of each own particle's position.
    let keys: Vec<(u32, u64)> = requests.iter().map(|r| (r.key.particle, r.key.index)).collect();
    assert_eq!(keys, vec![(0, 0), (0, 1), (2, 0), (2, 1), (4, 0), (4, 1), (6, 0), (6, 1), (8, 0), (8, 1)]);
    assert!(requests.iter().all(|r| r.candidate == CandidateId { particle: r.key.particle, serial: 0 }));
    assert!(requests.iter().all(|r| r.params.len() == 3));
    for r in &requests {
        g.tell(r, -0.5).unwrap();
    }
    // Every particle's neighbours (ring of 3) are odd, so live in group 1.
    let out = g.outbox();
    assert_eq!(out.len(), 5);
    for o in &out {
        let p = o.update.from;
        let mut expected = vec![(p + 1) % 10, (p + 9) % 10];
        expected.sort();
        assert_eq!(o.to, expected);
        assert_eq!((o.update.iteration, o.update.phase), (0, 0));
        assert_eq!(o.update.entries.len(), 1);
        assert_eq!(o.update.entries[0].stats.count, 2);
    }
    // Everybody waits for its neighbours now.
    assert!(g.requests().is_empty() && !g.done());
    assert!(g.outbox().is_empty());
}

#[test]
fn bad_tells_and_deliveries_are_refused() {
    let mut g = Group::new(&config(AlgorithmKind::Std), 1, 0, 2).unwrap();
    let r = g.requests()[0].clone();
    assert!(matches!(g.tell(&r, f64::NAN), Err(TellError::NotFinite(_))));
    g.tell(&r, 1.0).unwrap();
    assert_eq!(g.tell(&r, 1.0), Err(TellError::UnknownRequest { particle: r.key.particle, index: r.key.index }));
    let mut foreign = r.clone();
    foreign.key.particle = 1;
    assert!(matches!(g.tell(&foreign, 1.0), Err(TellError::UnknownRequest { .. })));

    let entry = |params: Vec<f64>, stats: Stats| CandidateStats {
        id: CandidateId { particle: 1, serial: 0 },
        contributor: 1,
        params,
        stats,
    };
    let update = |from: u32, entries| NeighbourUpdate { from, iteration: 0, phase: 0, entries };
    assert_eq!(
        g.deliver(&update(1, vec![entry(vec![0.0; 2], Stats::of(0.1))])),
        Err(DeliverError::WrongDimension { from: 1, expected: 3, found: 2 })
    );
    assert_eq!(g.deliver(&update(10, vec![])), Err(DeliverError::UnknownSender { from: 10, population: 10 }));
    let bad = Stats { count: 2, mean: f64::NAN, m2: 0.0 };
    assert!(matches!(g.deliver(&update(1, vec![entry(vec![0.0; 3], bad)])), Err(DeliverError::Invalid { .. })));
    // Particle 1 neighbours 0 and 2, both here: taken once, then a repeat.
    let good = update(1, vec![entry(vec![0.0; 3], Stats::of(-0.2))]);
    assert_eq!(g.deliver(&good), Ok(true));
    assert_eq!(g.deliver(&good), Ok(false));
    // Particle 4's neighbours (3 and 5) are odd: nobody here needs it.
    let from_even = NeighbourUpdate { from: 4, ..good.clone() };
    assert_eq!(g.deliver(&from_even), Ok(false));

    // A single group has every particle; once its first iteration is over,
    // an update of iteration 0 is stale.
    let mut whole = Group::new(&config(AlgorithmKind::Std), 1, 0, 1).unwrap();
    for r in whole.requests() {
        whole.tell(&r, -0.3).unwrap();
    }
    assert_eq!(whole.history().len(), 1);
    assert!(whole.outbox().is_empty(), "all neighbours are local");
    assert_eq!(whole.deliver(&good), Ok(false));
}

#[test]
fn a_lone_particle_runs_without_neighbours() {
    for kind in AlgorithmKind::ALL {
        let mut c = config(kind);
        c.pso.population = 1;
        if let Algorithm::OcbaC { .. } = c.algorithm {
            c.algorithm = Algorithm::OcbaC { iteration_budget: 6, initial_samples: 2, delta: 2 };
        }
        let mut g = Group::new(&c, 4, 0, 1).unwrap();
        let mut n = 0;
        while !g.done() {
            let rs = g.requests();
            assert!(!rs.is_empty(), "{kind}");
            for r in rs {
                g.tell(&r, -r.params.iter().map(|v| v * v).sum::<f64>()).unwrap();
                n += 1;
            }
            assert!(g.outbox().is_empty());
        }
        assert_eq!(g.history().len(), 3, "{kind}");
        assert_eq!(g.history()[2].evaluations, n);
    }
}

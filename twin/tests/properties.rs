//! Property tests (proptest) of the round trips a user relies on: a saved map loads with
//! bit-identical predictions, digest and bytes; a sweep's bytes read back to the same sweep; an
//! event's JSON reads back to the same event; FreMEn learned one observation at a time equals
//! FreMEn learned in a batch.

use events::{Event, IntegrateStats, ObjectState, SimTime, SweepData};
use proptest::prelude::*;
use twin::map::fremen::{preset_day_week, Fremen};
use twin::map::{store, Components, GridGeometry, Map4D, Ray, Sweep};

fn finite() -> impl Strategy<Value = f64> + Clone {
    prop_oneof![-1e6..1e6f64, -10.0..10.0f64, Just(0.0), Just(-0.0), Just(f64::MIN_POSITIVE), Just(1e300)]
}

/// A small map observed by random rays at random times, with random component selection.
fn learned_map() -> impl Strategy<Value = Map4D> {
    (
        (2u32..12, 2u32..10, 1u32..6),
        0usize..3,
        any::<bool>(),
        prop::collection::vec(
            (
                0i64..5 * 86_400_000,
                prop::collection::vec(([0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0], any::<bool>()), 1..30),
            ),
            1..25,
        ),
    )
        .prop_map(|(dims, order, significant, sweeps)| {
            let geom = GridGeometry::new([0.0; 3], 0.5, [dims.0, dims.1, dims.2]).unwrap();
            let mut m = Map4D::new(geom, twin::map::fremen::preset_day(), order.min(2)).unwrap();
            if significant {
                m.set_components(Components::Significant { alpha: 0.05 }).unwrap();
            }
            let size = [dims.0 as f32 * 0.5, dims.1 as f32 * 0.5, dims.2 as f32 * 0.5];
            for (t, rays) in sweeps {
                let rays = rays
                    .into_iter()
                    .map(|(u, hit)| Ray { end: [u[0] * size[0], u[1] * size[1], u[2] * size[2]], hit })
                    .collect();
                m.integrate(&Sweep { time: SimTime(t), origin: [0.1, 0.1, 0.1], rays }).unwrap();
            }
            m
        })
}

fn event() -> impl Strategy<Value = Event> {
    let t = (0i64..10 * 86_400_000).prop_map(SimTime);
    let xy = || [finite(), finite()];
    prop_oneof![
        (
            t.clone(),
            prop::collection::vec(0u32..96, 0..8),
            prop::collection::vec(finite(), 0..8),
            prop::collection::vec(0u32..96, 0..4)
        )
            .prop_map(|(time, slots, e_g, chosen)| Event::ScheduleMade { time, slots, e_g, chosen }),
        (t.clone(), prop::collection::vec(xy(), 0..6), prop::collection::vec(finite(), 0..6), finite())
            .prop_map(|(time, goals, e, e_g)| Event::PlanMade { time, goals, e, e_g }),
        (t.clone(), any::<usize>(), xy(), xy(), prop::collection::vec(xy(), 0..5), finite(), finite()).prop_map(
            |(time, goal, from, to, path, length, duration_s)| Event::NavigationStarted {
                time,
                goal,
                from,
                to,
                path,
                length,
                duration_s
            }
        ),
        (t.clone(), any::<u64>(), any::<[u64; 6]>()).prop_map(|(time, digest, s)| Event::MapUpdated {
            time,
            stats: IntegrateStats {
                rays: s[0],
                cells_new: s[1],
                cells_changed: s[2],
                cells_free: s[3],
                cells_occupied: s[4],
                dropped_nonfinite: s[5],
                ..Default::default()
            },
            digest
        }),
        (t.clone(), prop::collection::vec((any::<u32>(), "\\PC{0,12}", any::<u8>()), 0..5), any::<bool>()).prop_map(
            |(time, c, door_open)| Event::WorldChanged {
                time,
                changed: c.into_iter().map(|(column, name, state)| ObjectState { column, name, state }).collect(),
                door_open
            }
        ),
        (t.clone(), any::<u64>(), any::<u64>(), finite())
            .prop_map(|(time, wrong, observed, error)| Event::MetricsEvaluated { time, wrong, observed, error }),
        (t, finite(), finite()).prop_map(|(time, battery, power_w)| Event::Charging { time, battery, power_w }),
    ]
}

proptest! {
    // A fixed seed: the same cases on every run and machine (a failure is reproducible).
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261215),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_saved_map_loads_bit_for_bit(map in learned_map(), hours in prop::collection::vec(0i64..24 * 14, 1..4)) {
        let bytes = store::to_bytes(&map);
        let back = store::from_bytes(&bytes).unwrap();
        prop_assert_eq!(back.digest(), map.digest());
        prop_assert_eq!(store::to_bytes(&back), bytes, "the same content gives the same bytes");
        let n = map.geometry().len();
        let (mut a, mut b) = (vec![0.0f32; n], vec![0.0f32; n]);
        for h in hours {
            let t = SimTime(h * 3_600_000 + 17);
            map.predict(t, &mut a).unwrap();
            back.predict(t, &mut b).unwrap();
            prop_assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "predictions differ at {t}");
        }
    }

    #[test]
    fn a_sweep_reads_back_from_its_bytes(
        time in any::<i64>(), origin in [finite(), finite(), finite()], pan in 0u32..40, tilt in 0u32..20,
        band in (finite(), finite()), range in finite(), seed in any::<u64>(),
    ) {
        let n = (pan * tilt) as usize;
        let ranges: Vec<u16> = (0..n).map(|i| (seed.wrapping_mul(i as u64 + 1) >> 48) as u16).collect();
        let s = SweepData { time: SimTime(time), origin, pan, tilt, tilt_min_deg: band.0, tilt_max_deg: band.1, range, ranges };
        let back = SweepData::from_bytes(&s.to_bytes()).unwrap();
        prop_assert_eq!(back.to_bytes(), s.to_bytes());
        prop_assert_eq!(back, s);
    }

    #[test]
    fn an_event_reads_back_from_its_json(e in event()) {
        let json = serde_json::to_string(&e).unwrap();
        let back: Event = serde_json::from_str(&json).unwrap();
        prop_assert_eq!(serde_json::to_string(&back).unwrap(), json);
        prop_assert_eq!(back, e);
    }

    #[test]
    fn fremen_incremental_equals_batch(obs in prop::collection::vec((0i64..30 * 86_400_000, any::<bool>()), 1..300)) {
        let obs: Vec<(SimTime, f64)> = obs.into_iter().map(|(t, s)| (SimTime(t), if s { 1.0 } else { 0.0 })).collect();
        let (mut one, mut batch) = (Fremen::new(preset_day_week()).unwrap(), Fremen::new(preset_day_week()).unwrap());
        for &(t, s) in &obs {
            one.add(t, s);
        }
        batch.add_batch(&obs);
        prop_assert_eq!(one.observations(), batch.observations());
        prop_assert_eq!(one.mean(), batch.mean());
        for (a, b) in one.gamma().iter().zip(batch.gamma()) {
            for k in 0..2 {
                prop_assert!((a[k] - b[k]).abs() <= 1e-12 * obs.len() as f64, "γ {a:?} vs {b:?}");
            }
        }
        let (ma, mb) = (one.model(2).unwrap(), batch.model(2).unwrap());
        // Near-equal candidates may be ranked apart by the last bit; the models are compared
        // where they chose the same periods.
        let periods = |m: &twin::map::fremen::Model| m.components.iter().map(|c| c.period).collect::<Vec<_>>();
        prop_assume!(periods(&ma) == periods(&mb));
        for h in 0..48 {
            let t = SimTime(h * 1_800_000);
            prop_assert!((ma.predict(t) - mb.predict(t)).abs() <= 1e-9, "at {t}");
        }
    }
}

//! The people trainer on tiny recordings made here (no shared data).

use super::eval::{Errors, cv_forecast, model_forecast};
use super::fit::{Mlp, PeopleConfig, PeopleLoss, draw_all, export, save_run, train};
use super::samples::{Draw, Raw, draw, raw_samples};
use crate::data::eth_ucy::TickTrack;
use crate::model::Norm;
use crate::model::people::{INPUTS, OUTPUTS, PeopleFile};
use crate::sim::world::rng::Rng;

type B = crate::train::Backend;

fn track(id: u32, k0: i64, n: usize, f: impl Fn(f32) -> [f32; 2]) -> TickTrack {
    TickTrack {
        id,
        ped: id,
        k0,
        pos: (0..n).map(|k| f((k0 + k as i64) as f32 * 0.4)).collect(),
    }
}

/// A walker along +z at 1.2 m/s and a neighbour 2 m to the side at 1 m/s.
fn pair() -> Vec<TickTrack> {
    vec![
        track(0, 0, 30, |t| [0.0, 1.2 * t]),
        track(1, 0, 30, |t| [2.0, 1.0 * t]),
    ]
}

const CLEAN: Draw = Draw {
    noise: 0.0,
    mirror: false,
};

#[test]
fn a_straight_walker_needs_no_correction_and_the_wearer_is_the_neighbour() {
    let tracks = pair();
    let raw = raw_samples(&tracks, &mut Rng::new(1));
    // Each walker: ticks 1 ..= 30 - 11 (one past tick, ten future), the
    // other as wearer needs tick+3 present: both have it.
    assert_eq!(raw.len(), 2 * 19, "{}", raw.len());
    let mut rng = Rng::new(2);
    for r in &raw {
        let d = draw(r, CLEAN, &mut rng);
        assert!(d.y.iter().all(|v| v.abs() < 1e-4), "{:?}", d.y);
        let walker_is_p = r.p[0][0] == 0.0;
        let (pv, wv, wx) = if walker_is_p {
            (1.2, 1.0, 2.0)
        } else {
            (1.0, 1.2, 0.0)
        };
        let t = r.tick as f32 * 0.4;
        assert!((d.wearer.vel[1] - wv).abs() < 1e-4 && d.wearer.vel[0].abs() < 1e-5);
        assert!((d.wearer.plan[1] - wv).abs() < 1e-4, "{:?}", d.wearer.plan);
        assert!((d.wearer.odo[0] - wx).abs() < 1e-5 && (d.wearer.odo[1] - wv * t).abs() < 1e-3);
        // The person relative to the wearer now; the last history sample is now.
        let px = if walker_is_p { 0.0 } else { 2.0 };
        assert!((d.est.pos[0] - (px - wx)).abs() < 1e-5, "{:?}", d.est.pos);
        assert!(
            (d.est.pos[1] - (pv - wv) * t).abs() < 1e-3,
            "{:?}",
            d.est.pos
        );
        assert!((d.est.vel[1] - pv).abs() < 1e-3 && d.est.vel[0].abs() < 1e-5);
        assert_eq!(d.history.last().map(|h| h.rel), Some(d.est.pos));
        assert_eq!(d.history.last().map(|h| h.t_us), Some(d.wearer.t_us));
        assert_eq!(d.history.len(), r.past + 1);
        assert!(r.past <= super::samples::MAX_PAST);
        assert_eq!((d.est.pos_sd, d.est.vel_sd), (0.05, 0.1));
    }
    // Noisy draws are noisy, with the history cut and the sds raised.
    let noisy = Draw {
        noise: 1.0,
        mirror: false,
    };
    let d = draw(&raw[15], noisy, &mut rng);
    assert!(d.est.pos_sd >= 0.05 && d.history.len() <= raw[15].past + 1);
    assert!(d.y.iter().any(|v| v.abs() > 1e-3), "{:?}", d.y);
}

#[test]
fn no_neighbour_no_sample() {
    let alone = vec![track(0, 0, 30, |t| [0.0, 1.2 * t])];
    assert!(raw_samples(&alone, &mut Rng::new(1)).is_empty());
    // A neighbour beyond 10 m, or one who leaves before tick + 3, is none.
    let far = vec![alone[0].clone(), track(1, 0, 30, |t| [10.5, 1.2 * t])];
    assert!(raw_samples(&far, &mut Rng::new(1)).is_empty());
    let brief = vec![alone[0].clone(), track(1, 0, 3, |t| [1.0, 1.2 * t])];
    assert!(raw_samples(&brief, &mut Rng::new(1)).is_empty());
}

#[test]
fn eval_of_constant_velocity_on_a_straight_walker_is_zero() {
    let raw = raw_samples(&pair(), &mut Rng::new(1));
    let mut rng = Rng::new(3);
    let mut e = Errors::default();
    for r in &raw {
        let d = draw(r, CLEAN, &mut rng);
        e.add(&cv_forecast(&d), &d);
    }
    assert_eq!(e.n, raw.len() as u64);
    assert!(e.means().iter().all(|m| *m < 1e-3), "{:?}", e.means());
}

/// Walkers on circles (a constant turn), each with a straight neighbour:
/// constant velocity misses the turn, a model can learn it.
fn turning(n: usize) -> Vec<Raw> {
    let mut raw = Vec::new();
    let mut rng = Rng::new(11);
    for i in 0..n {
        let r = 4.0 + (i % 5) as f32;
        let w = 1.2 / r * if i % 2 == 0 { 1.0 } else { -1.0 };
        let a0 = i as f32;
        let c = [10.0 * i as f32, 0.0];
        let tracks = vec![
            track(0, 0, 24, move |t| {
                let a = a0 + w * t;
                [c[0] + r * a.cos(), c[1] + r * a.sin()]
            }),
            track(1, 0, 24, move |t| [c[0] + 1.5, c[1] + 1.0 * t]),
        ];
        raw.extend(raw_samples(&tracks, &mut rng));
    }
    raw
}

#[test]
fn a_short_run_learns_the_turn_constant_velocity_misses() {
    let raw = turning(40);
    assert!(raw.len() > 300, "{}", raw.len());
    let (train_raw, val_raw) = raw.split_at(raw.len() * 3 / 4);
    let cfg = PeopleConfig {
        hidden: vec![32, 32],
        epochs: 15,
        batch: 64,
        lr: 3e-3,
        lr_final: Some(3e-4),
        noise: 0.0,
        mirror: true,
        loss: PeopleLoss::Distance,
        seed: 1,
        select: true,
    };
    // Constant velocity's loss: the mean step distance of the targets.
    let (_, vy) = draw_all(val_raw, CLEAN, 1);
    let cv: f64 = vy
        .chunks_exact(2)
        .map(|d| d[0].hypot(d[1]) as f64)
        .sum::<f64>()
        / (vy.len() / 2) as f64;
    let t = train(
        &cfg,
        train_raw,
        val_raw,
        &super::harvest::Harvested::default(),
        "test",
        &mut |_| {},
    )
    .unwrap();
    let best = t.log.iter().map(|e| e.val_loss).fold(f64::MAX, f64::min);
    assert!(t.log[0].train_loss > t.log[14].train_loss, "{:?}", t.log);
    assert!(
        best < 0.6 * cv,
        "val {best} against constant velocity's {cv}"
    );
    // The exported model forecasts better than constant velocity too.
    let mut rng = Rng::new(5);
    let (mut a, mut b) = (Errors::default(), Errors::default());
    for r in val_raw {
        let d = draw(r, CLEAN, &mut rng);
        a.add(&cv_forecast(&d), &d);
        b.add(&model_forecast(&t.file.quantized(), &d), &d);
    }
    assert!(
        b.means()[3] < 0.8 * a.means()[3],
        "{:?} {:?}",
        b.means(),
        a.means()
    );

    // Export round-trips through the file, f32 and int8.
    let dir = tempfile::tempdir().unwrap();
    let (f, q) = save_run(dir.path(), &t).unwrap();
    assert_eq!(PeopleFile::load(&f).unwrap(), t.file);
    let back = PeopleFile::load(&q).unwrap();
    assert_eq!(back, t.file.quantized());
    assert!(
        std::fs::read_to_string(dir.path().join("log.csv"))
            .unwrap()
            .lines()
            .count()
            == 16
    );
}

#[test]
fn the_exported_file_computes_what_burn_computes() {
    let dev = Default::default();
    let mut m = Mlp::<B>::new(&[8, 6], &dev);
    // A non-zero head, so the comparison sees every layer.
    m.head = burn::nn::LinearConfig::new(6, OUTPUTS).init(&dev);
    let norm = Norm {
        mean: (0..INPUTS).map(|i| i as f32 * 0.1).collect(),
        std: (0..INPUTS).map(|i| 1.0 + i as f32 * 0.05).collect(),
    };
    let scale: Vec<f32> = (0..OUTPUTS).map(|i| 0.5 + i as f32 * 0.1).collect();
    let file = export(&m, &[8, 6], &norm, &scale, "test".into());
    file.validate().unwrap();
    let x: [f32; INPUTS] = std::array::from_fn(|i| (i as f32 * 0.37).sin());
    let xn: Vec<f32> = (0..INPUTS)
        .map(|i| (x[i] - norm.mean[i]) / norm.std[i])
        .collect();
    let t = burn::tensor::Tensor::<B, 2>::from_data(
        burn::tensor::TensorData::new(xn, [1, INPUTS]),
        &dev,
    );
    let ours: Vec<f32> = m.forward(t).into_data().to_vec().unwrap();
    let theirs = file.forward_f32(&x);
    for k in 0..OUTPUTS {
        assert!(
            (ours[k] * scale[k] - theirs[k]).abs() < 1e-4,
            "{k}: {} {}",
            ours[k] * scale[k],
            theirs[k]
        );
    }
}

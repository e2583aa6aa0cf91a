//! Occupant configurations run in lockstep on one compartment pulse, one per lane of the
//! CPU's f64 vectors: eight with AVX-512, four with AVX2.
//!
//! The training design runs every configuration of a vehicle class on the same pulses with the
//! same step, and one configuration's step is a short chain of dependent operations. Here the
//! configurations' steps share each vector instruction: every contact's branches become
//! masks and selects, computed in the order [`Model::run_prepared`] computes them, so each
//! lane's response is its model's own to the bit for every finite state (a test holds all 48
//! configurations to it at both widths; the vector min/max take the scalar's non-NaN operand
//! order). One body of code, `lockstep_impl!`, is compiled for each instruction set over
//! that set's few vector operations; a wider vector does the same operations on more lanes.
//! Without AVX2 — the release build targets baseline x86-64 — the configurations run one by
//! one: lanes in scalar code were measured no faster (docs/performance.md).

use indicatif::ProgressBar;
use rayon::prelude::*;

use super::surrogate::{Model, PreparedPulse, Response};
use super::OccupantError;

/// How many configurations this CPU runs in lockstep: 8 with AVX-512, 4 with AVX2, else 1 (one
/// after another). The stage batches the configurations of a pulse by this many.
pub(crate) fn width() -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        if avx512::available() {
            return avx512::W;
        }
        if avx2::available() {
            return avx2::W;
        }
    }
    1
}

/// Run each of `models` on `prepared`: in lockstep when there are as many as a vector's lanes
/// of an instruction set the CPU has (8 for AVX-512, 4 for AVX2), the models share the
/// integration settings and all have a spine and a neck (every model of the parameter table
/// does); otherwise one after another. The responses are [`Model::run_prepared`]'s.
pub(crate) fn run_lanes(
    models: &[&Model],
    prepared: &PreparedPulse,
) -> Vec<Result<Response, OccupantError>> {
    #[cfg(target_arch = "x86_64")]
    if in_lockstep(models, prepared) {
        let finish = |records: Vec<(Option<(f64, f64)>, super::surrogate::Record)>| {
            records
                .into_iter()
                .zip(models)
                .map(|((fire, rec), m)| m.finish(fire, rec))
                .collect()
        };
        if let Ok(lanes) = <[&Model; avx512::W]>::try_from(models) {
            if avx512::available() {
                return finish(avx512::run(lanes, prepared).into());
            }
        }
        if let Ok(lanes) = <[&Model; avx2::W]>::try_from(models) {
            if avx2::available() {
                return finish(avx2::run(lanes, prepared).into());
            }
        }
    }
    models.iter().map(|m| m.run_prepared(prepared)).collect()
}

/// Every job (a model on one of `prepared`'s pulses, by index) run in parallel, the jobs of a
/// pulse in lockstep batches of [`width`] ([`run_lanes`]: the same responses to the bit).
/// `keep` turns job j's response into what the caller keeps, inside its batch, so that the
/// recorded samples do not outlive it. The results are in the order of `jobs`; `progress`
/// advances by job.
pub(crate) fn run_jobs<T: Send>(
    jobs: &[(&Model, usize)],
    prepared: &[PreparedPulse],
    progress: &ProgressBar,
    keep: impl Fn(usize, Response) -> Result<T, OccupantError> + Sync,
) -> Result<Vec<T>, OccupantError> {
    let mut by_pulse: Vec<Vec<usize>> = vec![Vec::new(); prepared.len()];
    for (j, &(_, k)) in jobs.iter().enumerate() {
        by_pulse[k].push(j);
    }
    let width = width();
    let batches: Vec<(usize, &[usize])> = by_pulse
        .iter()
        .enumerate()
        .flat_map(|(k, js)| js.chunks(width).map(move |c| (k, c)))
        .collect();
    let kept = batches
        .par_iter()
        .map(|&(k, js)| {
            let models: Vec<&Model> = js.iter().map(|&j| jobs[j].0).collect();
            let responses = run_lanes(&models, &prepared[k]);
            progress.inc(js.len() as u64);
            js.iter()
                .zip(responses)
                .map(|(&j, r)| Ok((j, keep(j, r?)?)))
                .collect::<Result<Vec<_>, OccupantError>>()
        })
        .collect::<Result<Vec<_>, OccupantError>>()?;
    let mut kept: Vec<(usize, T)> = kept.into_iter().flatten().collect();
    kept.sort_unstable_by_key(|(j, _)| *j);
    Ok(kept.into_iter().map(|(_, x)| x).collect())
}

/// Whether `models` can run in lockstep on `prepared`.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn in_lockstep(models: &[&Model], prepared: &PreparedPulse) -> bool {
    let Some(first) = models.first() else {
        return false;
    };
    models.iter().all(|m| {
        prepared.fits(m)
            && m.step_s == first.step_s
            && m.output_step_s == first.output_step_s
            && m.spine.is_some()
            && m.neck.is_some()
    })
}

/// The lockstep run over a vector type `V` of `W` f64 lanes and its mask type `M`, for the
/// target feature `$feature`. The invoking module supplies `W`, `V`, `M`, `available()` and the
/// operations: `splat`, `zero`, `load`, `store`, `add`, `sub`, `mul`, `div`, `min` and `max`
/// (x86's: the second operand for a NaN; the body wraps `max` as `max_keep`), the ordered
/// comparisons `le`, `ge`, `gt`, `lt`, `eq`, the mask operations `either`, `both`, `and_not`
/// (not the first and the second), `all`, and `select(mask, if_set, if_clear)`, `abs`,
/// `unit_with_sign_of` (±1 with the sign bit of x).
#[cfg(target_arch = "x86_64")]
macro_rules! lockstep_impl {
    ($feature:literal) => {
        use crate::occupant::restraint::{Contact, ContactState};
        use crate::occupant::surrogate::{
            friction_ramp, BagDeployment, Model, PreparedPulse, Record, FRICTION_SPEED_MPS, G,
        };

        /// The record of every lane (with its bag's fire time), in lockstep.
        pub(super) fn run(
            models: [&Model; W],
            prepared: &PreparedPulse,
        ) -> [(Option<(f64, f64)>, Record); W] {
            assert!(available(), "the lockstep run needs {}", $feature);
            // SAFETY: `lockstep` needs only the target feature, which the CPU has (asserted
            // above).
            unsafe { lockstep(models, prepared) }
        }

        /// Scalar `a.max(b)` of every lane where either may be NaN: the non-NaN one. x86's max
        /// returns its second operand when either is NaN (or both are zero), so the operand
        /// that cannot be NaN goes second.
        #[target_feature(enable = $feature)]
        #[inline]
        fn max_keep(maybe_nan: V, kept: V) -> V {
            max(maybe_nan, kept)
        }

        /// [`Contact`]s, one a lane, with their memories; an absent element has a gap no
        /// travel closes.
        #[derive(Clone, Copy)]
        struct Contacts {
            gap: V,
            k: V,
            plateau: V,
            damping: V,
            depth: V,
            unload_k: V,
            stroke: V,
            plateau_defl: V,
            max_defl: V,
            max_force: V,
            /// Some lane damps / has a damping ramp: otherwise those terms are skipped (every
            /// lane takes the undamped or unramped branch).
            any_damping: bool,
            any_ramp: bool,
        }

        impl Contacts {
            #[target_feature(enable = $feature)]
            fn new(contacts: [Option<&Contact>; W], states: [ContactState; W]) -> Self {
                let absent = Contact::new(f64::INFINITY, 1.0);
                let c = contacts.map(|c| *c.unwrap_or(&absent));
                Contacts {
                    gap: load(&c.map(|c| c.gap_m)),
                    k: load(&c.map(|c| c.stiffness)),
                    plateau: load(&c.map(|c| c.plateau_n)),
                    damping: load(&c.map(|c| c.damping)),
                    depth: load(&c.map(|c| c.damping_depth_m)),
                    // the scalar unloading line computes unload_ratio × stiffness first
                    unload_k: load(&c.map(|c| c.unload_ratio * c.stiffness)),
                    stroke: load(&c.map(|c| c.stroke_m)),
                    plateau_defl: load(&c.map(|c| c.plateau_defl_m())),
                    max_defl: load(&states.map(|s| s.max_defl)),
                    max_force: load(&states.map(|s| s.max_force)),
                    any_damping: c.iter().any(|c| c.damping != 0.0),
                    any_ramp: c.iter().any(|c| c.damping_depth_m > 0.0),
                }
            }

            /// [`Contact::force`] of every lane at travel `x`, rate `v`, engagement `e`.
            #[target_feature(enable = $feature)]
            #[inline]
            fn force(&mut self, x: V, v: V, e: V) -> V {
                let zero = zero();
                let one = splat(1.0);
                let d = sub(x, self.gap);
                let idle = either(le(d, zero), le(e, zero));
                let loading = ge(d, self.max_defl);
                let bottomed = sub(sub(d, self.plateau_defl), self.stroke);
                // (k·d).min(plateau): x86's min gives its second operand for a NaN
                let f_load = add(
                    min(mul(self.k, d), self.plateau),
                    mul(self.k, max_keep(bottomed, zero)),
                );
                let f_unload = max_keep(
                    sub(self.max_force, mul(self.unload_k, sub(self.max_defl, d))),
                    zero,
                );
                let elastic = select(loading, f_load, f_unload);
                let commit = and_not(idle, loading);
                self.max_defl = select(commit, d, self.max_defl);
                self.max_force = select(commit, f_load, self.max_force);
                let plain = max_keep(mul(e, elastic), zero);
                let f = if self.any_damping {
                    let ramp = if self.any_ramp {
                        let in_ramp = both(gt(self.depth, zero), lt(d, self.depth));
                        select(in_ramp, div(d, self.depth), one)
                    } else {
                        one
                    };
                    let damped =
                        max_keep(mul(e, add(elastic, mul(mul(ramp, self.damping), v))), zero);
                    let undamped = eq(self.damping, zero);
                    select(undamped, plain, damped)
                } else {
                    plain
                };
                select(idle, zero, f)
            }
        }

        /// `Model::run_prepared` for the lanes up to the record.
        #[target_feature(enable = $feature)]
        fn lockstep(
            models: [&Model; W],
            prepared: &PreparedPulse,
        ) -> [(Option<(f64, f64)>, Record); W] {
            let step_s = models[0].step_s;
            let every = models[0].output_every();
            let n_steps = prepared.decel.len() - 1;
            let fire = models.map(|m| m.fire(prepared));
            let mut bag = fire.map(BagDeployment::new);
            let mut rec: [Record; W] =
                std::array::from_fn(|_| Record::with_capacity(n_steps / every + 2));
            let lane = |f: &dyn Fn(&Model) -> f64| models.map(f);
            let spine = models.map(|m| m.spine.expect("checked by in_lockstep"));
            let neck = models.map(|m| m.neck.expect("checked by in_lockstep"));
            // the scalar step multiplies by these reciprocals, computed the same way
            let inv_head = load(&lane(&|m| 1.0 / m.head_kg));
            let inv_body = load(&lane(&|m| 1.0 / m.body_kg));
            let inv_lower = load(&lane(&|m| 1.0 / m.lower_kg));
            let belt_share = load(&lane(&|m| m.belt_share));
            let bag_share = load(&lane(&|m| m.bag_share));
            let structure_share = load(&lane(&|m| m.structure_share));
            let seat = load(&lane(&|m| m.seat_friction * m.lower_kg * G));
            let sp_k = load(&spine.map(|s| s.stiffness));
            let sp_flex = load(&spine.map(|s| s.flexion_stiffness));
            let sp_travel = load(&spine.map(|s| s.flexion_travel_m));
            let sp_c = load(&spine.map(|s| s.damping));
            let nk_k = load(&neck.map(|n| n.0));
            let nk_travel = load(&neck.map(|n| n.1));
            let nk_stop = load(&neck.map(|n| n.2));
            let nk_c = load(&neck.map(|n| n.3));
            let state = |i: usize| models.map(|m| m.initial.contacts[i]);
            // in the order of `State::contacts`: belt, lap, knee, body, head, bag on body and head
            let mut belt = Contacts::new(models.map(|m| m.belt.as_ref()), state(0));
            let mut lap = Contacts::new(models.map(|m| m.lap.as_ref()), state(1));
            let mut knee = Contacts::new(models.map(|m| m.knee.as_ref()), state(2));
            let mut body = Contacts::new(models.map(|m| m.body_contact.as_ref()), state(3));
            let mut head = Contacts::new(models.map(|m| m.head_contact.as_ref()), state(4));
            let mut bag_body = Contacts::new(models.map(|m| m.bag_body.as_ref()), state(5));
            let mut bag_head = Contacts::new(models.map(|m| m.bag_head.as_ref()), state(6));
            let mut ub = load(&lane(&|m| m.initial.ub));
            let mut vb = load(&lane(&|m| m.initial.vb));
            let mut uh = load(&lane(&|m| m.initial.uh));
            let mut vh = load(&lane(&|m| m.initial.vh));
            let mut ul = load(&lane(&|m| m.initial.ul));
            let mut vl = load(&lane(&|m| m.initial.vl));
            let (mut chest_max, mut knee_max) = (zero(), zero());
            let (mut ub_max, mut uh_max) = (zero(), zero());
            let zero = zero();
            let one = splat(1.0);
            let dt = splat(step_s);
            let friction_speed = splat(FRICTION_SPEED_MPS);
            let twenty = splat(20.0);
            let mut until_output = 0usize;
            for (step, &d) in prepared.decel.iter().enumerate() {
                let t = step as f64 * step_s;
                let bag_e = load(&std::array::from_fn(|l| bag[l].at(t)));
                let f_belt = belt.force(ub, vb, one);
                let f_lap = lap.force(ul, vl, one);
                let f_knee = knee.force(ul, vl, one);
                // `SpineLink::force` at x = ub − ul, v = vb − vl
                let x = sub(ub, ul);
                let stiff = mul(sp_k, x);
                let flex = mul(sp_flex, x);
                let past = add(mul(sp_flex, sp_travel), mul(sp_k, sub(x, sp_travel)));
                let elastic = select(le(x, zero), stiff, select(le(x, sp_travel), flex, past));
                let f_spine = add(elastic, mul(sp_c, sub(vb, vl)));
                // seat friction μ·m·g·tanh(vl / speed): ±1 where |vl / speed| ≥ 20 (as
                // `friction_ramp`), tanh lane by lane only where some lane needs it
                let r = div(vl, friction_speed);
                let saturated = ge(abs(r), twenty);
                let ramp = if all(saturated) {
                    unit_with_sign_of(r)
                } else {
                    let v = store(vl);
                    load(&v.map(friction_ramp))
                };
                let f_seat = mul(seat, ramp);
                let f_body = body.force(ub, vb, one);
                let f_bag_b = bag_body.force(ub, vb, bag_e);
                let f_head = head.force(uh, vh, one);
                let f_bag_h = bag_head.force(uh, vh, bag_e);
                let rn = sub(uh, ub);
                let f_neck = add(
                    add(
                        mul(nk_k, rn),
                        mul(nk_stop, max_keep(sub(rn, nk_travel), zero)),
                    ),
                    mul(nk_c, sub(vh, vb)),
                );
                // `Model::forces`, term for term and in its order
                let decel_b = mul(
                    sub(add(add(f_belt, max_keep(f_bag_b, f_body)), f_spine), f_neck),
                    inv_body,
                );
                let decel_l = mul(sub(add(add(f_lap, f_knee), f_seat), f_spine), inv_lower);
                let decel_h = mul(add(f_neck, max_keep(f_bag_h, f_head)), inv_head);
                let chest_load = add(
                    mul(belt_share, f_belt),
                    max_keep(mul(bag_share, f_bag_b), mul(structure_share, f_body)),
                );
                chest_max = max_keep(chest_load, chest_max);
                knee_max = max_keep(f_knee, knee_max);
                ub_max = max_keep(ub, ub_max);
                uh_max = max_keep(uh, uh_max);
                if until_output == 0 {
                    let (h, b) = (store(decel_h), store(decel_b));
                    for l in 0..W {
                        rec[l].sample(t, h[l], b[l]);
                    }
                    until_output = every;
                }
                until_output -= 1;
                // `Model::advance`
                let dv = splat(d);
                vb = add(vb, mul(sub(dv, decel_b), dt));
                ub = add(ub, mul(vb, dt));
                vh = add(vh, mul(sub(dv, decel_h), dt));
                uh = add(uh, mul(vh, dt));
                vl = add(vl, mul(sub(dv, decel_l), dt));
                ul = add(ul, mul(vl, dt));
            }
            let (c, k, u, h) = (
                store(chest_max),
                store(knee_max),
                store(ub_max),
                store(uh_max),
            );
            let mut out = fire.map(|f| (f, Record::default()));
            for (l, (o, mut r)) in out.iter_mut().zip(rec).enumerate() {
                r.peaks(c[l], k[l], u[l], h[l]);
                o.1 = r;
            }
            out
        }

        #[cfg(test)]
        mod tests {
            use super::*;

            #[test]
            fn vector_contacts_give_each_contacts_force_and_memory() {
                if !available() {
                    eprintln!(
                        "no {} on this CPU: its lockstep contacts are not used, not tested",
                        $feature
                    );
                    return;
                }
                // every branch: idle, loading on the line, on the plateau, bottomed, unloading
                // to 0, damping with and without a ramp, a bag part-way inflated, an absent
                // element (the last lane)
                let c = [
                    Contact::new(0.01, 1000.0)
                        .with_plateau(30.0)
                        .with_stroke(0.02)
                        .with_unload_ratio(3.0),
                    Contact::new(0.0, 2000.0).with_damping(50.0, 0.02),
                    Contact::new(0.02, 500.0)
                        .with_plateau(5.0)
                        .with_damping(10.0, 0.0),
                ];
                let present = |l: usize| (l + 1 < W).then(|| &c[l % c.len()]);
                // SAFETY: the CPU has the target feature (checked above).
                let mut lanes = unsafe {
                    Contacts::new(std::array::from_fn(present), [ContactState::default(); W])
                };
                let mut states = [ContactState::default(); W];
                let mut rng = 0x2545_f491_4f6c_dd1du64;
                let mut uniform = || {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    (rng >> 11) as f64 / (1u64 << 53) as f64
                };
                for _ in 0..5_000 {
                    let x: [f64; W] = std::array::from_fn(|_| 0.1 * uniform() - 0.02);
                    let v: [f64; W] = std::array::from_fn(|_| 4.0 * uniform() - 2.0);
                    let e: [f64; W] =
                        std::array::from_fn(|_| (1.4 * uniform() - 0.2).clamp(0.0, 1.0));
                    // SAFETY: as above.
                    let (f, md, mf) = unsafe {
                        let f = lanes.force(load(&x), load(&v), load(&e));
                        (store(f), store(lanes.max_defl), store(lanes.max_force))
                    };
                    for l in 0..W - 1 {
                        let want = c[l % c.len()].force(&mut states[l], x[l], v[l], e[l]);
                        assert_eq!(
                            f[l].to_bits(),
                            want.to_bits(),
                            "lane {l}: {x:?} {v:?} {e:?}"
                        );
                        assert_eq!(md[l].to_bits(), states[l].max_defl.to_bits());
                        assert_eq!(mf[l].to_bits(), states[l].max_force.to_bits());
                    }
                    assert_eq!(f[W - 1].to_bits(), 0.0f64.to_bits());
                }
            }
        }
    };
}

/// The arithmetic and comparisons of a vector type `V` (mask type `M`) under `$feature`:
/// `add`, `sub`, `mul`, `div` from the four intrinsics; `min`, `max` (x86's: the second operand
/// for a NaN or a tie); the ordered, quiet comparisons `le`, `ge`, `gt`, `lt`, `eq`.
#[cfg(target_arch = "x86_64")]
macro_rules! vector_ops {
    ($feature:literal, $add:ident, $sub:ident, $mul:ident, $div:ident) => {
        vector_ops!(@binary $feature, add $add, sub $sub, mul $mul, div $div);
    };
    ($feature:literal, $min:ident, $max:ident) => {
        vector_ops!(@binary $feature, min $min, max $max);
    };
    ($feature:literal, compare $cmp:ident) => {
        vector_ops!(@compare $feature, $cmp, le _CMP_LE_OQ, ge _CMP_GE_OQ, gt _CMP_GT_OQ,
            lt _CMP_LT_OQ, eq _CMP_EQ_OQ);
    };
    (@binary $feature:literal, $($name:ident $op:ident),*) => {
        $(
            #[target_feature(enable = $feature)]
            #[inline]
            fn $name(a: V, b: V) -> V {
                $op(a, b)
            }
        )*
    };
    (@compare $feature:literal, $cmp:ident, $($name:ident $predicate:ident),*) => {
        $(
            #[target_feature(enable = $feature)]
            #[inline]
            fn $name(a: V, b: V) -> M {
                $cmp::<$predicate>(a, b)
            }
        )*
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! Four lanes of AVX2's `__m256d`; masks are vectors of all-ones or all-zeros lanes.
    use std::arch::x86_64::*;

    pub(super) const W: usize = 4;
    type V = __m256d;
    type M = __m256d;

    /// Whether the CPU has AVX2.
    pub(super) fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(a: &[f64; W]) -> V {
        // SAFETY: `a` is four readable f64; the load is unaligned.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn store(v: V) -> [f64; W] {
        let mut a = [0.0; W];
        // SAFETY: `a` is four writable f64; the store is unaligned.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn splat(x: f64) -> V {
        _mm256_set1_pd(x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn zero() -> V {
        _mm256_setzero_pd()
    }
    vector_ops!(
        "avx2",
        _mm256_add_pd,
        _mm256_sub_pd,
        _mm256_mul_pd,
        _mm256_div_pd
    );
    vector_ops!("avx2", _mm256_min_pd, _mm256_max_pd);
    vector_ops!("avx2", compare _mm256_cmp_pd);

    #[target_feature(enable = "avx2")]
    #[inline]
    fn either(a: M, b: M) -> M {
        _mm256_or_pd(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn both(a: M, b: M) -> M {
        _mm256_and_pd(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn and_not(not: M, and: M) -> M {
        _mm256_andnot_pd(not, and)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn all(m: M) -> bool {
        _mm256_movemask_pd(m) == 0b1111
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn select(m: M, if_set: V, if_clear: V) -> V {
        _mm256_blendv_pd(if_clear, if_set, m)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn abs(x: V) -> V {
        _mm256_andnot_pd(splat(-0.0), x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn unit_with_sign_of(x: V) -> V {
        _mm256_or_pd(_mm256_and_pd(x, splat(-0.0)), splat(1.0))
    }

    lockstep_impl!("avx2");
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! Eight lanes of AVX-512's `__m512d`; masks are the eight bits of `__mmask8`.
    use std::arch::x86_64::*;

    pub(super) const W: usize = 8;
    type V = __m512d;
    type M = __mmask8;

    /// Whether the CPU has AVX-512 (its foundation set is all this uses).
    pub(super) fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx512f")
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    fn load(a: &[f64; W]) -> V {
        // SAFETY: `a` is eight readable f64; the load is unaligned.
        unsafe { _mm512_loadu_pd(a.as_ptr()) }
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    fn store(v: V) -> [f64; W] {
        let mut a = [0.0; W];
        // SAFETY: `a` is eight writable f64; the store is unaligned.
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), v) };
        a
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    fn splat(x: f64) -> V {
        _mm512_set1_pd(x)
    }
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn zero() -> V {
        _mm512_setzero_pd()
    }
    vector_ops!(
        "avx512f",
        _mm512_add_pd,
        _mm512_sub_pd,
        _mm512_mul_pd,
        _mm512_div_pd
    );
    vector_ops!("avx512f", _mm512_min_pd, _mm512_max_pd);
    vector_ops!("avx512f", compare _mm512_cmp_pd_mask);

    #[inline]
    fn either(a: M, b: M) -> M {
        a | b
    }
    #[inline]
    fn both(a: M, b: M) -> M {
        a & b
    }
    #[inline]
    fn and_not(not: M, and: M) -> M {
        !not & and
    }
    #[inline]
    fn all(m: M) -> bool {
        m == 0xff
    }
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn select(m: M, if_set: V, if_clear: V) -> V {
        _mm512_mask_blend_pd(m, if_clear, if_set)
    }
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn abs(x: V) -> V {
        _mm512_abs_pd(x)
    }
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn unit_with_sign_of(x: V) -> V {
        let sign = _mm512_and_epi64(_mm512_castpd_si512(x), _mm512_set1_epi64(i64::MIN));
        _mm512_castsi512_pd(_mm512_or_epi64(sign, _mm512_castpd_si512(splat(1.0))))
    }

    lockstep_impl!("avx512f");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occupant::surrogate::{CompartmentPulse, OccupantConfig};
    use crate::occupant::{Precrash, SurrogateParams};

    /// A half-sine compartment pulse of `peak_g` over `ms`, recorded to 0.2 s.
    fn half_sine(peak_g: f64, ms: f64) -> CompartmentPulse {
        let t_s: Vec<f64> = (0..=2000).map(|i| i as f64 * 1e-4).collect();
        let decel_g = t_s
            .iter()
            .map(|&t| {
                if t <= ms / 1000.0 {
                    peak_g * (std::f64::consts::PI * t / (ms / 1000.0)).sin()
                } else {
                    0.0
                }
            })
            .collect();
        CompartmentPulse { t_s, decel_g }
    }

    #[test]
    fn lockstep_runs_give_each_models_own_response_to_the_bit() {
        #[cfg(target_arch = "x86_64")]
        for (set, has) in [
            ("AVX2", avx2::available()),
            ("AVX-512", avx512::available()),
        ] {
            if !has {
                eprintln!("no {set} on this CPU: its lockstep is not used, not tested");
            }
        }
        let params = SurrogateParams::embedded();
        let dummies = crate::dummy::DummyTable::embedded();
        let configs = OccupantConfig::all();
        let braking = Precrash {
            decel_g: 0.6,
            duration_s: 0.4,
        };
        // a crash below the bag's threshold, a moderate and a severe one; with and without
        // the pre-crash phase
        let pulses = [
            half_sine(8.0, 90.0),
            half_sine(22.0, 80.0),
            half_sine(45.0, 70.0),
        ];
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for precrash in [None, Some(&braking)] {
            let models =
                crate::occupant::stage::surrogate_models(&params, &dummies, &configs, precrash);
            let ordered: Vec<&Model> = configs.iter().map(|c| &models[c]).collect();
            for pulse in &pulses {
                let prepared = PreparedPulse::new(pulse, ordered[0]).unwrap();
                // both vector widths (each in lockstep where the CPU has its instruction set)
                for lanes in [4, 8] {
                    for chunk in ordered.chunks(lanes) {
                        assert!(in_lockstep(chunk, &prepared));
                        for (m, got) in chunk.iter().zip(run_lanes(chunk, &prepared)) {
                            let (got, want) = (got.unwrap(), m.run_prepared(&prepared).unwrap());
                            assert_eq!(bits(&got.head_g), bits(&want.head_g));
                            assert_eq!(bits(&got.body_g), bits(&want.body_g));
                            assert_eq!(
                                [got.chest_load_n, got.femur_kn, got.max_body_travel_m]
                                    .map(f64::to_bits),
                                [want.chest_load_n, want.femur_kn, want.max_body_travel_m]
                                    .map(f64::to_bits)
                            );
                            assert_eq!(got, want);
                        }
                    }
                }
            }
        }
    }
}

//! The robust geometric refinement (step 4 of the [module documentation](super)):
//! Levenberg-Marquardt on `|W(y − c)| − 1` with a truncated Huber loss at a fixed σ, σ
//! refreshed at the solution.

use super::{
    finite9, valid_point, visit, EllipsoidError, FitOptions, Frame, Histogram, Params, Points,
    Projected, M9, V9,
};
use crate::fit::coverage::Coverage;
use crate::fit::numeric::Normal;
use crate::{c, Real};

pub(super) struct GeometricPass<T> {
    pub(super) h: M9<T>,
    pub(super) g: V9<T>,
    pub(super) cost: T,
    pub(super) sum_r2: T,
    pub(super) sum_w: T,
    /// Σ|∂r/∂c|² over the points used: `1/|∂r/∂c|` is the local radius, which turns the
    /// relative residual into a distance from the surface.
    pub(super) sum_grad2: T,
    pub(super) used: usize,
    pub(super) rejected: usize,
    pub(super) hist: Histogram<T>,
    pub(super) coverage: Coverage<T>,
}

pub(super) fn geometric_pass<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    frame: &Frame<T>,
    params: &Params<T>,
    huber: T,
    reject: T,
) -> GeometricPass<T> {
    let mut normal = Normal::new();
    let mut out = GeometricPass {
        h: M9::zeros(),
        g: V9::zeros(),
        cost: T::zero(),
        sum_r2: T::zero(),
        sum_w: T::zero(),
        sum_grad2: T::zero(),
        used: 0,
        rejected: 0,
        hist: Histogram::new(),
        coverage: Coverage::new(),
    };
    let half: T = c(0.5);
    let huber = huber.min(reject);
    let capped = huber * (reject - half * huber);
    let w_mat = params.w;
    visit(points, 1, |x, weight| {
        if !valid_point(&x, weight) {
            return;
        }
        let d = frame.map(&x) - params.centre;
        let u = w_mat * d;
        let n = u.norm();
        if !(n.is_finite() && n > T::zero()) {
            out.rejected += 1;
            return;
        }
        let r = n - T::one();
        // The standardised residual z = r·√(w/w̄) carries the loss.
        let root = frame.standardise(weight);
        let z = r * root;
        let za = z.abs();
        out.hist.add(za, T::one());
        if za > reject {
            out.rejected += 1;
            out.cost += capped;
            return;
        }
        // Newton weights of the Huber loss in z: ψ'(z)·(w/w̄) (or 0) in H, ψ(z)·√(w/w̄) in g,
        // ψ(z) = clamp(z, ±huber).
        let (curvature, influence) = if za <= huber {
            out.cost += half * z * z;
            (root * root, root * z)
        } else {
            out.cost += huber * (za - half * huber);
            (T::zero(), root * huber * z.signum())
        };
        out.used += 1;
        out.sum_r2 += weight * r * r;
        out.sum_w += weight;
        // dr/dc = −W·u/n; dr/dW_ij = (u_i d_j + u_j d_i)/n for i ≠ j, u_i d_i/n on the diagonal.
        let inv = n.recip();
        let un = u * inv;
        let _ = out.coverage.add_unit(&un, weight);
        let jc = -(w_mat * un);
        out.sum_grad2 += jc.norm_squared();
        let j = [
            jc.x,
            jc.y,
            jc.z,
            un.x * d.x,
            un.y * d.y,
            un.z * d.z,
            un.x * d.y + un.y * d.x,
            un.x * d.z + un.z * d.x,
            un.y * d.z + un.z * d.y,
        ];
        normal.add_split(&j, curvature, influence);
    });
    let (h, g) = normal.finish();
    out.h = h;
    out.g = g;
    out
}

pub(super) struct Accepted<T> {
    pub(super) params: Params<T>,
    pub(super) pass: GeometricPass<T>,
    pub(super) projected: Projected<T>,
}

/// What the refinement needs besides the points.
pub(super) struct Geometry<'a, T> {
    pub(super) frame: &'a Frame<T>,
    pub(super) basis: &'a M9<T>,
    pub(super) k: usize,
    pub(super) floor: T,
}

pub(super) struct Refined<T> {
    pub(super) state: Accepted<T>,
    pub(super) iterations: u32,
    pub(super) converged: bool,
    pub(super) sigma: T,
}

/// `δᵀHδ / σ²`: the squared length of the damped step in standard errors.
pub(super) fn significance<T: Real>(
    pass: &GeometricPass<T>,
    projected: &Projected<T>,
    damping: T,
    sigma: T,
    floor: T,
) -> T {
    let scale = pass.hist.sigma(floor).unwrap_or(sigma);
    projected.predicted(damping) / (scale * scale)
}

/// Levenberg-Marquardt from `start` at a fixed σ, one pass per iteration; σ re-estimated at
/// the solution (at most `sigma_updates` times) and the refinement restarted when it moved by
/// more than 25%.
pub(super) fn refine<T: Real, P: Points<T> + ?Sized>(
    points: &P,
    geometry: &Geometry<'_, T>,
    start: Params<T>,
    mut sigma: T,
    options: &FitOptions<T>,
) -> Result<Refined<T>, EllipsoidError> {
    let Geometry {
        frame,
        basis,
        k,
        floor,
    } = *geometry;
    let mut updates_left = options.sigma_updates;
    let mut candidate = start;
    let mut accepted: Option<Accepted<T>> = None;
    let mut damping: T = c(1e-4);
    let mut iterations = 0u32;
    let mut converged = false;
    loop {
        if iterations >= u32::from(options.max_iterations.max(1)) {
            break;
        }
        iterations += 1;
        let pass = geometric_pass(
            points,
            frame,
            &candidate,
            options.huber * sigma,
            options.reject * sigma,
        );
        let better = accepted.as_ref().is_none_or(|a| pass.cost <= a.pass.cost);
        if better {
            let projected = Projected::new(&pass.h, &pass.g, basis, k)?;
            accepted = Some(Accepted {
                params: candidate,
                pass,
                projected,
            });
            damping = (damping * c(0.1)).max(c(1e-12));
        } else {
            damping *= c(10.0);
        }
        let Some(state) = accepted.as_ref() else {
            return Err(EllipsoidError::Singular);
        };
        let step = -state.projected.solve(damping);
        let stalled = damping > c(1e8);
        if !finite9(&step) {
            return Err(EllipsoidError::Singular);
        }
        // The step in units of the parameters' standard errors: below 1% it changes nothing
        // that the data can tell.
        let significance = significance(&state.pass, &state.projected, damping, sigma, floor);
        if step.norm() <= options.tolerance || significance < c(1e-4) || stalled {
            converged = true;
            let fresh = state.pass.hist.sigma(floor).unwrap_or(sigma);
            let moved = fresh > sigma * c(1.25) || fresh < sigma * c(0.8);
            if updates_left > 0 && moved {
                updates_left -= 1;
                sigma = fresh;
                candidate = state.params;
                accepted = None;
                damping = c(1e-4);
                converged = false;
                continue;
            }
            break;
        }
        candidate = Params::from_vector(&(state.params.to_vector() + step));
    }
    let state = accepted.ok_or(EllipsoidError::Singular)?;
    Ok(Refined {
        state,
        iterations,
        converged,
        sigma,
    })
}

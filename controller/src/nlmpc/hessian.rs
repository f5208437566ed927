//! The positive semidefinite projection of the SQP's stage Hessian blocks ([`super::sqp`]):
//! negative eigenvalues clipped to zero, at the block's concrete size.

use super::shooting::{StageHessian, NZU_PLANAR, NZU_ROLL};
use nalgebra::allocator::Allocator;
use nalgebra::{Const, DefaultAllocator, DimDiff, DimSub, SMatrix, SymmetricEigen, U1};

/// A stage block projected onto the positive semidefinite matrices: its eigen-decomposition
/// with negative eigenvalues clipped to zero (exact when the block is already semidefinite).
pub(super) fn psd_projection<const NZU: usize>(h: &StageHessian<NZU>) -> StageHessian<NZU> {
    match NZU {
        NZU_PLANAR => resized(&clip_negative(resized::<NZU, NZU_PLANAR>(h))),
        NZU_ROLL => resized(&clip_negative(resized::<NZU, NZU_ROLL>(h))),
        _ => unreachable!("a shooting stage has {NZU_PLANAR} or {NZU_ROLL} inputs"),
    }
}

/// The same square matrix as another const size (`N == M` where it is called).
fn resized<const N: usize, const M: usize>(h: &SMatrix<f64, N, N>) -> SMatrix<f64, M, M> {
    debug_assert_eq!(N, M);
    SMatrix::<f64, M, M>::from_fn(|a, c| h[(a, c)])
}

/// `h` with its negative eigenvalues clipped to zero, at a concrete size (nalgebra's symmetric
/// eigen-decomposition needs one).
fn clip_negative<const M: usize>(h: SMatrix<f64, M, M>) -> SMatrix<f64, M, M>
where
    Const<M>: DimSub<U1>,
    DefaultAllocator: Allocator<DimDiff<Const<M>, U1>>,
{
    let mut eig = SymmetricEigen::<f64, Const<M>>::new(h);
    eig.eigenvalues.apply(|v| *v = v.max(0.0));
    eig.recompose()
}

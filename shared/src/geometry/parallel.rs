//! Data-parallel loops of the kernels: rayon with the `parallel` feature, a plain serial loop
//! without it, so a single-threaded build gives the same results in the same order.

/// `(0..len).map(f).collect()`, in parallel when the `parallel` feature is on (order kept).
pub(crate) fn map_indices<T, F>(len: usize, f: F) -> Vec<T>
where
    T: Send,
    F: Fn(usize) -> T + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..len).into_par_iter().map(f).collect()
    }
    #[cfg(not(feature = "parallel"))]
    {
        (0..len).map(f).collect()
    }
}

/// Folds `0..len` into accumulators made by `identity` and merges them with `combine`
/// (one accumulator when serial). `combine` must be associative.
pub(crate) fn fold_indices<A, I, F, C>(len: usize, identity: I, fold: F, combine: C) -> A
where
    A: Send,
    I: Fn() -> A + Sync + Send,
    F: Fn(A, usize) -> A + Sync + Send,
    C: Fn(A, A) -> A + Sync + Send,
{
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        (0..len)
            .into_par_iter()
            .fold(&identity, fold)
            .reduce(&identity, combine)
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = &combine;
        (0..len).fold(identity(), fold)
    }
}

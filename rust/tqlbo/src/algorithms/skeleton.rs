//! Skeleton extraction by iterative Laplacian contraction (thesis ch. 6; Au et al. 2008).

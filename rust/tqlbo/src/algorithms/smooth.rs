//! Implicit Laplacian smoothing and Enhance/Inflate (thesis eq. 3-8, 4-2, 4-3).

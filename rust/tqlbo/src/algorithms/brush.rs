//! The Enhance sculpt brush: the normalized Laplacian of the vertices inside the brush sphere (thesis §3.5).

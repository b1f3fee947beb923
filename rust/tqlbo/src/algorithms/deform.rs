//! Laplacian deformation: bind once, re-solve for moved anchors (thesis ch. 5, eq. 5-2).

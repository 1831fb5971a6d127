//! Analytic form-factor kernels (to be written).

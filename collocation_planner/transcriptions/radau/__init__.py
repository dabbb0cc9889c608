"""Radau IIA (Legendre-Gauss-Radau) orthogonal collocation."""

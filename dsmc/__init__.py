"""Direct simulation Monte Carlo of the homogeneous cooling state (never imports ``acoustics``)."""

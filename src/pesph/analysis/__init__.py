"""Post-processing: friends-of-friends groups, matter power spectra, halo mass functions."""

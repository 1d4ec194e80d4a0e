"""Plant models in plain numpy (no gymnasium import): tethers and the F-15-like fighter."""

"""Model-based controllers and estimators: pseudospectral solver, receding horizon, filters."""

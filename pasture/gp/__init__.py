"""Gaussian-process forecasting, the paper's second comparison: space-time kernels by name
(`kernels`), exact regression with marginal-likelihood hyperparameters and grid predictions by
the kernels' separable structure (`regression`), and the forecaster that feeds it random pixels
of the input maps (`forecast`) around a prior mean (`priors`). Mutual-information placement on
its prior lives with the other objectives (`pasture.planning.mutual_information`)."""

#: The fewest training points a hyperparameter fit takes (params.yaml's `gp.points` is bounded
#: by it without importing the torch-based regression).
MIN_POINTS = 10

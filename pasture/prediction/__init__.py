"""Prediction: sequence models that forecast future heightmaps and their per-pixel spread.

Every model maps `inputs` (B, T_in, C_in, M, N) and `future` (B, T_out, C_f) to (B, T_out, M, N)
in normalised height units, as `from_stem(stem(inputs, future), inputs, future)`: the
deterministic `stem` (everything before the first dropout) runs once per MC dropout forecast.
Models and baselines (no training) are chosen by name: `pasture.registry.get_model` and
`get_baseline`.
"""

"""Intermittent multi-robot deployment: where and when UAVs measure, under a per-day and a
total-days budget, planned from the predictor's variance maps.

`problem` holds the instance (variance maps, robots, budget), plans and the one feasibility
oracle every policy uses; `objectives` the set functions chosen by name (`paper`,
`variance_reduction`, `mutual_information` from `mutual_information`, exact on the full grid by
the kernel's structure); `greedy` the paper's Algorithm 1 with exact marginal gains (lazy only
where the objective is submodular) and a brute force for tiny instances; `policies` the
policies by name; `deployment` one deployment planned on a forecast by a policy's name (what
`pasture plan`, the monitoring flow and the season's adaptive schedule do); `update` simulated measurements and the forecast update they give; `trials`
the Monte Carlo trials of the plan stage and `pipelines` the forecaster x placement factorial
of the paper's second comparison (DL against a Gaussian process).
"""

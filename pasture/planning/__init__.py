"""Intermittent multi-robot deployment: where and when UAVs measure, under a per-day and a
total-days budget, planned from the predictor's variance maps.

`problem` holds the instance (variance maps, robots, budget), plans and the one feasibility
oracle every policy uses; `objectives` the set functions chosen by name (`paper`,
`variance_reduction`); `greedy` the paper's Algorithm 1 with exact marginal gains (lazy only
where the objective is submodular) and a brute force for tiny instances; `policies` the
policies by name; `update` simulated measurements and the forecast update they give.
"""

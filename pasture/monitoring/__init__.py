"""Monitoring a pasture through a season: the daily nowcast (what the field is today, from the
flights so far and the forecaster between them), the deployment budget of a season, and the
closed-loop season simulation that compares deployment schedules.

`nowcast` holds the daily state and how a flight's map or a plan's point measurements correct
it; `budget` the deployment days a season leaves a plan; `season` plays a whole season for
several schedules (`get_schedule`) on a known field.
"""

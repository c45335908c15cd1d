"""Evaluation: forecast accuracy and uncertainty metrics, aggregated over forecasts."""

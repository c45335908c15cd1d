"""Forecasters of whole fields behind one interface (`interface.Forecaster`), pysteps style:
a trained network, every simple baseline, the crop-model ensemble and each fitted Gaussian
process. Scoring (`pasture.evaluation.protocol`), the Monte Carlo trials and the planners take
any of them; adding one is a class here and a name in `pasture.registry.FORECASTERS`."""

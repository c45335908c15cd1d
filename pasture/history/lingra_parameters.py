"""LINGRA's parameter defaults and production levels, as data: the params schema checks a
user's parameter names against them without importing the model."""

from __future__ import annotations

from typing import Literal

ProductionLevel = Literal["potential", "water_limited", "nitrogen_limited"]
MODEL_CLASSES = {
    "potential": "Lingra10_PP",
    "water_limited": "Lingra10_WLP_CWB",
    "nitrogen_limited": "Lingra10_NWLP_CWB_CNB",
}

#: Generic perennial ryegrass (LINGRA's published RyeGrass set) plus the values pcse requires
#: that the published file lacks (RDRshading, RDRdrought, TemperatureSoilinit).
DEFAULT_CROP: dict[str, float | list[float]] = {
    "LAIcrit": 4.0, "LAIinit": 0.1, "LUEmax": 2.8,
    "LUEreductionRadiationTB": [0, 1, 10, 1, 40, 0.33],
    "LUEreductionSoilTempTB": [-20, 0, 6, 0, 9, 1, 40, 1],
    "PartitioningRootsTB": [-10, 0.263, 0, 0.263, 1, 0.165],
    "RDRbase": 0.01, "RDRshading": 0.03, "RDRdrought": 0.05, "SiteFillingMax": 0.693,
    "TempBase": 6.0, "TillerNumberinit": 7000.0, "WeightREinit": 200.0, "WeightRTinit": 4.0,
    "CO2A": 360.0, "KDIFTB": [0, 0.6, 2, 0.6], "SLA": 0.0025,
    "TillerFormRateA0": 0.335, "TillerFormRateB0": 0.067, "TillerFormRateA8": 0.867,
    "TillerFormRateB8": 0.183, "TSUMmax": 600.0, "TemperatureSoilinit": 0.0,
    "CFET": 1.0, "DEPNR": 3.0, "IAIRDU": 0, "IOX": 0, "RDI": 10.0, "RRI": 1.2, "RDMCR": 40.0,
}
#: Nitrogen parameters of the N-limited model (not published for RyeGrass: plausible values).
DEFAULT_CROP_NITROGEN: dict[str, float | list[float]] = {
    "NMAXLV_TB": [0, 0.0334, 10, 0.0334], "NMAXRT_FR": 0.5, "NCRIT_FR": 1.0,
    "NRESIDLV": 0.004, "NRESIDRT": 0.002, "NLUE": 1.1, "NSLA": 0.5, "RDRnitrogen": 0.05,
    "NUPTAKE_MAX": 5.0,
}
#: A fine-loamy Iowa Mollisol (volumetric water contents, cm, cm/day).
DEFAULT_SOIL: dict[str, float | list[float]] = {
    "SMFCF": 0.33, "SMW": 0.15, "SM0": 0.45, "CRAIRC": 0.06, "SOPE": 10.0, "KSUB": 2.0,
    "RDMSOL": 100.0,
}
DEFAULT_SITE: dict[str, float | list[float]] = {
    "IFUNRN": 0, "SSMAX": 0.0, "SSI": 0.0, "WAV": 10.0, "NOTINF": 0.0, "SMLIM": 0.33,
}
#: Steady soil N supply (a one-off NSOILBASE pool would be used up in the first year).
DEFAULT_SITE_NITROGEN: dict[str, float | list[float]] = {
    "NSOILBASE": 0.0, "NSOILBASE_FR": 0.02, "NAVAILI": 20.0, "BG_N_SUPPLY": 0.35,
}

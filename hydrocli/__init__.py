"""hydrocli: a reproducible experiment pipeline for electro-hydraulic force servo test benches."""

__version__ = "0.1.0"

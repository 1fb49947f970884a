import warnings
from pathlib import Path

warnings.simplefilter("ignore")
FIGURES = Path(__file__).resolve().parent / "figures"
FIGURES.mkdir(exist_ok=True)

"""Training of every model on one scaffold (scaffold.py); each model brings its network, batches and loss."""
from .inbetween import train_inbetween
from .pose import train

__all__ = ["train", "train_inbetween"]

import numpy as np
import pytest

from labkit.synth import SynthConfig, write_campaign


@pytest.fixture
def rng():
    """A seeded generator: every random test is reproducible."""
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def synth_campaign(tmp_path_factory):
    """A small synthetic campaign (all four waveform formats) and its truth."""
    root = tmp_path_factory.mktemp("synth") / "campaign"
    cfg = SynthConfig(W_grid=(0.0, 0.0049, 0.0069, 0.010, 0.020), duration_s=0.05)
    truth = write_campaign(root, seed=7, cfg=cfg)
    return root, truth

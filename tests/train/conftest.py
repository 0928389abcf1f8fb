"""Training tests run on one torch thread: small models on a shared 2-core machine are faster that way,
and results do not depend on the thread count."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)

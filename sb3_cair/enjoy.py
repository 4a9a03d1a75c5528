"""``python -m sb3_cair.enjoy``: rl-zoo3's enjoy script with CAIR (see :mod:`sb3_cair.zoo`)."""

from sb3_cair.zoo import enjoy

if __name__ == "__main__":
    enjoy()

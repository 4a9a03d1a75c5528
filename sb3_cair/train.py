"""``python -m sb3_cair.train``: rl-zoo3's train script with CAIR (see :mod:`sb3_cair.zoo`)."""

from sb3_cair.zoo import train

if __name__ == "__main__":
    train()

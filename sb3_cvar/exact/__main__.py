"""``python -m sb3_cvar.exact``: print the optimal static-CVaR values of the paper's finite benchmarks."""

from sb3_cvar.exact.table import main

if __name__ == "__main__":
    main()

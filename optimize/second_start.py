"""Entry point of the optimiser's second start in its own process (``optimize.nlp``)."""

from anchorsim.optimize.nlp import second_start_main

if __name__ == "__main__":
    second_start_main()

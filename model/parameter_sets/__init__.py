"""Built-in parameter sets, one module each; values carry their sources."""

from . import paper, paper_fit

BUILTIN = {"paper": paper.values, "paper-fit": paper_fit.values}

"""Symbolic model inspection: the model as a person reads it.

    expr.py       SX -> a small expression tree; text, solving for one unknown, inlining
    equations.py  the flat system as read: aliases, assignments in a computing order, residuals
    model.py      components and connections as written, with the flat system: inspect's text and JSON
    sources.py    what the mechanism file wrote for each parameter
    structure.py  incidence, block-triangular order, differential index, spy plot
    latex.py      the same equations as LaTeX
    diagram.py    components as boxes, connections as lines coloured by domain
"""

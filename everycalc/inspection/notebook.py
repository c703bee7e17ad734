"""A notebook cell shows a Mechanism or its Dae as the model it is: the views are
installed on those classes from here, so the model (mechanism.py, dae.py) never imports
its inspection and the two stay one-way: inspection reads the model."""
from __future__ import annotations

import html

from ..dae import Dae
from ..mechanism import Mechanism


def _mechanism_latex(mech: Mechanism) -> str:
    """Components' equations, connections, the flat system."""
    from .latex import mechanism_latex

    return "$$" + mechanism_latex(mech) + "$$"


def _mechanism_html(mech: Mechanism) -> str:
    from .model import lines

    return f"<pre>{html.escape(chr(10).join(lines(mech)))}</pre>"


def _dae_latex(dae: Dae) -> str:
    from .latex import dae_latex

    return "$$" + dae_latex(dae) + "$$"


def _dae_html(dae: Dae) -> str:
    from .equations import flat_html

    return flat_html(dae)


def install() -> None:
    """The notebook views (IPython's _repr_latex_, _repr_html_) on Mechanism and Dae."""
    Mechanism._repr_latex_, Mechanism._repr_html_ = _mechanism_latex, _mechanism_html
    Dae._repr_latex_, Dae._repr_html_ = _dae_latex, _dae_html

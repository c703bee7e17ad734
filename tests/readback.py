"""Reading printed equations back: a small evaluator of their text, independent of the printer.

Python's ``ast`` parses each expression (``^`` read as a power, dotted names as the
model's names, ``der(x)`` as the derivative's name); clamp and bound are written out
here from their documented definitions (README, docs/inspection.md).
"""
import ast
import math


# -- the documented named functions, written out independently -------------------------------

def clamp(x, lo, hi):
    w = 1e-6 * hi

    def phi(u):
        return 0.0 if u <= -1 else u if u >= 1 else (u + 1) ** 3 * (3 - u) / 16
    y = x - w * phi((x - hi) / w)
    return y + w * phi((lo - y) / w)


def bound(x, lo, hi):
    w = 1e-6 * hi
    if x > hi:
        return hi + w * math.tanh((x - hi) / w)
    if x < lo:
        return lo + w * math.tanh((x - lo) / w)
    return x


OPERATORS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
             ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}
FUNCTIONS = {"clamp": clamp, "bound": bound, "cos": math.cos, "sin": math.sin, "sqrt": math.sqrt,
             "tanh": math.tanh, "exp": math.exp, "log": math.log}


def dotted(node) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{dotted(node.value)}.{node.attr}"
    raise ValueError(f"not a name: {ast.dump(node)}")


def evaluate(expr: str, env: dict) -> float:
    """The value of a printed expression (``^`` is a power); names from env."""
    tree = ast.parse(expr.replace("^", "**"), mode="eval").body

    def ev(n):
        if isinstance(n, ast.Constant):
            return float(n.value)
        if isinstance(n, (ast.Name, ast.Attribute)):
            return env[dotted(n)]
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub):
            return -ev(n.operand)
        if isinstance(n, ast.BinOp):
            a, b = ev(n.left), ev(n.right)
            return OPERATORS[type(n.op)](a, b)
        if isinstance(n, ast.Call):
            fn = dotted(n.func)
            if fn == "der":
                return env[f"der({dotted(n.args[0])})"]
            return FUNCTIONS[fn](*[ev(a) for a in n.args])
        raise ValueError(f"cannot evaluate {ast.dump(n)} in {expr!r}")

    return ev(tree)


def terms_scale(expr: str, env: dict) -> float:
    """The expression evaluated with every term's magnitude added (|a| + |b| for a sum
    or a difference, |a|*|b| for a product): the size its rounding errors have."""
    tree = ast.parse(expr.replace("^", "**"), mode="eval").body

    def mag(n):
        if isinstance(n, ast.UnaryOp):
            return mag(n.operand)
        if isinstance(n, ast.BinOp) and isinstance(n.op, (ast.Add, ast.Sub)):
            return mag(n.left) + mag(n.right)
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Mult):
            return mag(n.left) * mag(n.right)
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Div):
            return mag(n.left) / abs(evaluate(ast.unparse(n.right), env))
        return abs(evaluate(ast.unparse(n), env))

    return mag(tree)


# -- reading the text back ------------------------------------------------------------------

def statements(text: str) -> dict[str, list[str]]:
    """Section -> its statements, continuation lines joined and comments dropped.

    In the components section, a line with a comment or a ``:=`` is a parameter (kept
    apart) and the rest are the equations as written."""
    out, section, sub = {}, None, None
    for line in text.splitlines():
        indent = len(line) - len(line.lstrip())
        body = line.split("    # ")[0].strip()
        if indent == 0:
            section, sub = line.split(" (")[0].split(":")[0], None
            continue
        if section == "flat system" and indent == 2:
            sub = line.strip().split(" (")[0].split(",")[0].rstrip(":")
            sub = None if sub.startswith(("states", "algebraic")) else sub
            continue
        if section == "components" and indent == 2:
            continue
        key = sub or section
        if section == "components" and indent == 4:
            key = ("parameters" if "    # " in line or " := " in body else "variables" if body.startswith("variables:")
                   else "components")
        if indent == (2 if section == "connections" else 4):
            out.setdefault(key, []).append(body)
            last = key
        else:                                   # a continuation line
            out[last][-1] += " " + body
    return out



"""The compiled loop: Dormand-Prince 5(4) in C (loop.c) around CasADi's generated code (loop.py), built and cached by build.py."""

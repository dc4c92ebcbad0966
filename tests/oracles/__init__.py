"""Numpy references of the package's laws, run only by the tests.

Each is an independent implementation, in plain numpy, of a law that the package
implements once (in floats, or as symbolic expressions evaluated in C++); the tests
compare the package's implementation with it. The package does not import them.
"""

"""The linear layer: trim and numerical linearization along the path, and the adapters to
python-control and MATLAB.
"""

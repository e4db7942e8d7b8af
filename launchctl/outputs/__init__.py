"""The outputs: figures (matplotlib), Rerun recordings, the margin and campaign reports,
and the HTML helpers. Reports read results and draw.
"""

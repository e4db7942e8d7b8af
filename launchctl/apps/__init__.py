"""The applications on top: the ``lvctl`` command line, the study (``make demo``), the
study-folder workspace and the requirements file every command reads. Nothing in the
package imports them.
"""

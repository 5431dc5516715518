"""After a run (or beside it): analyses, static checks, plots, animation, viewer, sweep reports."""

"""The reproduction grid: cells of a comparison run as Ray tasks (``runner``), and the report of
their results with interquartile means and bootstrap confidence intervals (``report``)."""

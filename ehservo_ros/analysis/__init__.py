"""
Bag analysis: read recorded runs, detect the experiment, compute metrics, write the report.

Uses numpy, scipy.signal, matplotlib (Agg canvas) and the control core's metrics; no rclpy.
The entry points ``make run`` and ``ehservo analyze`` use::

    from ehservo_ros.analysis import analyze_bags, format_table4, format_table5
    analyses = analyze_bags(['runs/latest/sine_13hz_pid', ...])
    print(format_table4(analyses))
    print(format_table5(analyses))
"""

from .analyze import analyze_bag, analyze_bags, BagAnalysis
from .bagdata import AnalysisError, read_bag
from .report import default_out_dir, format_summary, write_report
from .tables import (double_ten_bandwidths, format_bandwidth, format_chirps, format_comparison,
                     format_reproduction, format_setpoints, format_steps, format_table4,
                     format_table5)

__all__ = [
    'AnalysisError',
    'BagAnalysis',
    'analyze_bag',
    'analyze_bags',
    'read_bag',
    'default_out_dir',
    'format_summary',
    'write_report',
    'double_ten_bandwidths',
    'format_bandwidth',
    'format_chirps',
    'format_comparison',
    'format_reproduction',
    'format_setpoints',
    'format_steps',
    'format_table4',
    'format_table5',
]

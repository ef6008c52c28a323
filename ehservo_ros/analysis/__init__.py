"""
Bag analysis: read recorded runs, detect the experiment, compute metrics, write the report.

Uses numpy, matplotlib (Agg backend) and the control core's metrics; no rclpy.
"""

__all__ = []

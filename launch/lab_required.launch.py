"""Included by lab.launch.py and lab.launch.xml (not a lab of its own): every process of the launch
is required.  When one exits while the launch is not shutting down (the selector refusing its
parameters, a crash), the launch fails: it says which process exited with what status, shuts down
the others and exits non-zero.  (A node's ``on_exit: shutdown`` would stop the others too, but
with status 0; a launch's status is non-zero only when an action or event handler fails.)"""

from launch import LaunchDescription
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit


def generate_launch_description():
    def fail_the_launch(event, context):
        if context.is_shutdown:  # Ctrl-C, or another node's exit: the others are being stopped
            return None
        raise RuntimeError(f"{event.process_name} exited with status {event.returncode}; every node of the lab "
                           "is required, so the lab is shut down")

    return LaunchDescription([RegisterEventHandler(OnProcessExit(on_exit=fail_the_launch))])

"""Starting the stack: the launch files, the project CLI for the pip world, the demo, the process launcher and
graph client they share, and the TF publisher.

The top of the workspace: it may import the controller, teleop and recording packages; none of them imports it.
"""
